"""MAVLink addresses as ``musv live`` takes them: pymavlink connection strings, checked early.

Standard library only, so that the scenario loader and the command line can
refuse a malformed address before pymavlink is imported or a socket is opened.
The forms accepted are pymavlink's (``mavutil.mavlink_connection``):

* ``udpin:HOST:PORT`` (also ``udp:``): listen; the usual shore-station form,
  the boat (its companion computer or radio bridge) sends to this port;
* ``udpout:HOST:PORT`` (also ``udpbcast:``): send to a boat that listens;
* ``tcp:HOST:PORT`` (connect) and ``tcpin:HOST:PORT`` (listen);
* a serial device, ``/dev/ttyUSB0`` or ``COM3``, optionally ``,BAUD``.
"""

from __future__ import annotations

NETWORK_SCHEMES = ("udpin", "udp", "udpout", "udpbcast", "tcp", "tcpin")


def address_problem(text: object) -> str | None:
    """Why ``text`` is not a usable MAVLink address, or ``None`` when it is.

    Only the form is checked; whether the host resolves or the port is free
    is learnt when the connection is opened.
    """
    if not isinstance(text, str) or not text.strip():
        return f"expected a MAVLink address such as 'udpin:0.0.0.0:14550', got {text!r}"
    scheme, sep, rest = text.partition(":")
    if sep and scheme in NETWORK_SCHEMES:
        host, sep2, port = rest.rpartition(":")
        if not sep2 or not host:
            return f"expected {scheme}:HOST:PORT, got {text!r}"
        if not port.isdigit() or not 1 <= int(port) <= 65535:
            return f"expected a port 1-65535 in {text!r}, got {port!r}"
        return None
    device, sep, baud = text.partition(",")
    if device.startswith("/dev/") or device.upper().startswith("COM"):
        if sep and not (baud.isdigit() and int(baud) > 0):
            return f"expected a serial device with an optional baud rate, DEVICE[,BAUD], got {text!r}"
        return None
    return (f"expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a "
            f"serial device, got {text!r}")
