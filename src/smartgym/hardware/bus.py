"""A python-can bus by name: ``virtual`` (in one process), ``udp_multicast`` (across processes), or any interface
python-can supports (``socketcan`` for a real adapter on Linux, ``pcan``, ``kvaser``...).

``udp_multicast`` is python-can's bus of UDP datagrams to a multicast group, one datagram a frame (msgpack). Here it is
kept on this machine: its socket sends through the loopback interface with a time to live of 0 and joins the group
there, so the frames of an emulator and of a session never leave the host (python-can's own bus sends on the
default route's interface with a hop limit of 1: onto the local network). Only IPv4 groups work so (Linux's loopback
interface carries IPv4 multicast, not IPv6). Every member of the group receives every frame, its own included.
"""

from __future__ import annotations

import socket
import struct
from typing import Any

import can
from can.interfaces.udp_multicast import UdpMulticastBus
from can.interfaces.udp_multicast.bus import GeneralPurposeUdpMulticastBus

__all__ = ["DEFAULT_GROUP", "BusError", "open_bus"]

#: python-can's default IPv4 group (administratively scoped, 239.0.0.0/8)
DEFAULT_GROUP = UdpMulticastBus.DEFAULT_GROUP_IPv4
DEFAULT_PORT = 43113
LOOPBACK = "127.0.0.1"


class BusError(ValueError):
    """A bus that cannot be opened: one line, ``<key>: <what>; <what would do>``."""

    def __init__(self, key: str, problem: str, hint: str = ""):
        self.key = key
        super().__init__(f"{key}: {problem}; {hint}" if hint else f"{key}: {problem}")


class _LoopbackMulticast(GeneralPurposeUdpMulticastBus):
    """python-can's multicast socket, with the group joined and sent to on the loopback interface only."""

    def _create_socket(self, address_family: socket.AddressFamily) -> socket.socket:
        if address_family != socket.AF_INET:
            raise OSError("only IPv4 multicast runs on the loopback interface")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if hasattr(socket, "SO_REUSEPORT"):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            loopback = socket.inet_aton(LOOPBACK)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, loopback)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, struct.pack("@I", self.hop_limit))
            sock.bind(("", self.port))
            group = socket.inet_aton(self.group)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, group + loopback)
        except OSError:
            sock.close()
            raise
        self.timestamp_nanosecond = False  # the receive time comes from SIOCGSTAMP (python-can's fallback)
        return sock


class LoopbackUdpMulticastBus(UdpMulticastBus):
    """python-can's ``udp_multicast`` bus kept on this machine (the module's docstring)."""

    def __init__(self, channel: str = DEFAULT_GROUP, port: int = DEFAULT_PORT, **kwargs: Any) -> None:
        from can.interfaces.udp_multicast.utils import is_msgpack_installed

        is_msgpack_installed()
        can.BusABC.__init__(self, channel, **kwargs)
        self._multicast = _LoopbackMulticast(channel, port, 0)
        self._can_protocol = can.CanProtocol.CAN_20
        self.channel_info = f"udp_multicast {channel}:{port} on {LOOPBACK}"


def open_bus(interface: str, channel: str | None = None, **kwargs: Any) -> can.BusABC:
    """The bus ``interface`` on ``channel`` (for ``udp_multicast``, an IPv4 group, optionally ``group:port``); a
    :class:`BusError` naming ``bus`` or ``channel`` when it cannot be opened."""
    if interface == "udp_multicast":
        group, port = channel or DEFAULT_GROUP, DEFAULT_PORT
        if group.count(":") == 1:
            group, _, p = group.partition(":")
            if not p.isdigit() or not 0 < int(p) < 65536:
                raise BusError("channel", f"{channel!r}: the port {p!r} is not in 1-65535", "give GROUP or GROUP:PORT")
            port = int(p)
        try:
            if not socket.inet_aton(group)[0] & 0xF0 == 0xE0 or group.count(".") != 3:
                raise OSError
        except OSError:
            raise BusError(
                "channel",
                f"{channel!r} is not an IPv4 multicast group",
                f"give one in 224.0.0.0/4, such as {DEFAULT_GROUP} (IPv6 groups do not run on the loopback interface)",
            ) from None
        try:
            return LoopbackUdpMulticastBus(group, port, **kwargs)
        except (OSError, can.CanError) as e:
            raise BusError("bus", f"udp_multicast on {group}:{port} cannot be opened ({e})") from None
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (OSError, can.CanError, ValueError, ImportError, NotImplementedError) as e:
        known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        if interface not in can.interfaces.VALID_INTERFACES:
            raise BusError("bus", f"{interface!r} is no python-can interface", f"give one of {known}") from None
        reason = " ".join(str(e).split()) or type(e).__name__
        raise BusError("bus", f"{interface} on channel {channel!r} cannot be opened ({reason})") from None
