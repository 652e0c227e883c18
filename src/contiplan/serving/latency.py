"""What a server may ask of the operating system for a shorter round trip (Linux; opt-in).

Two requests, each held only while :meth:`contiplan.serving.Server.serve` runs and each refused
with one line where the system does not permit it (docs/serving.md#latency):

- :func:`realtime`: the serving thread and ZeroMQ's I/O thread at a SCHED_FIFO priority, so a
  request takes a core from any ordinary process at once.
- :func:`cpu_latency`: a CPU latency QoS request (``/dev/cpu_dma_latency``), so an idle CPU
  wakes within the given time; 0 keeps idle CPUs polling instead of halting. A request that
  comes to a sleeping server then starts on a CPU already awake (on a virtual machine: without
  the hypervisor's exit and wake-up of a halted virtual CPU). The kernel drops the request when
  its file is closed, on any exit of the process, a kill included.
"""

from __future__ import annotations

import contextlib
import os
import stat
import struct
from typing import Any

from contiplan.errors import InvalidInputError

# Linux's CPU latency QoS device: a process's request lasts while it holds the file open.
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"
# Largest CPU latency one may ask for, us (a wake-up limit of a second limits nothing).
MAX_CPU_LATENCY_US = 1_000_000


def check_realtime_priority(priority: object) -> int | None:
    """``priority`` if it is None or a SCHED_FIFO priority this system has (1..99 on Linux);
    else InvalidInputError."""
    if priority is None:
        return None
    if not hasattr(os, "sched_setscheduler"):
        raise InvalidInputError("a real-time priority needs Linux (sched_setscheduler)")
    low, high = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    return _integer_in(priority, low, high, "real-time priority")


@contextlib.contextmanager
def realtime(priority: int | None) -> Any:
    """The calling thread, and the threads it starts meanwhile (ZeroMQ's), at SCHED_FIFO
    ``priority`` (none when None); its scheduling as before afterwards.

    Raises:
        InvalidInputError: The system does not permit it (root or CAP_SYS_NICE, or an
            RLIMIT_RTPRIO of at least ``priority``, is needed).
    """
    if priority is None:
        yield
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        raise InvalidInputError(
            f"real-time priority {priority} not permitted ({exc.strerror}): it needs root, "
            "CAP_SYS_NICE or an RLIMIT_RTPRIO of at least the priority"
        ) from None
    try:
        yield
    finally:
        os.sched_setscheduler(0, policy, param)


def check_cpu_latency(latency_us: object) -> int | None:
    """``latency_us`` if it is None or an integer number of us in 0..``MAX_CPU_LATENCY_US``;
    else InvalidInputError."""
    if latency_us is None:
        return None
    return _integer_in(latency_us, 0, MAX_CPU_LATENCY_US, "CPU latency", " us")


def _integer_in(value: object, low: int, high: int, what: str, unit: str = "") -> int:
    """``value`` if it is an integer (not a bool) in ``low..high``; else InvalidInputError."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise InvalidInputError(
            f"the {what} is an integer from {low} to {high}{unit}, got {value!r:.40}"
        )
    return value


@contextlib.contextmanager
def cpu_latency(latency_us: int | None) -> Any:
    """Every CPU of the machine held to wake within ``latency_us`` (us) while in the block (a
    CPU latency QoS request; nothing when None); the request withdrawn afterwards.

    It applies to the whole machine, not this process alone: with 0, every idle CPU polls,
    which keeps it busy (power, heat, and on a virtual machine the host's CPU time).

    Raises:
        InvalidInputError: The system has no CPU latency QoS device (or something else is at
            its path), or does not permit the request (the device is root's unless a udev
            rule gives it to a group).
    """
    if latency_us is None:
        yield
        return
    try:
        # non-blocking: a FIFO in the device's place must not hang the server
        device = os.open(CPU_LATENCY_DEVICE, os.O_WRONLY | os.O_CLOEXEC | os.O_NONBLOCK)
    except FileNotFoundError:
        raise InvalidInputError(
            f"a CPU latency limit needs Linux's CPU latency QoS ({CPU_LATENCY_DEVICE}), "
            "which this system lacks"
        ) from None
    except OSError as exc:
        raise InvalidInputError(
            f"cannot hold CPU latency {latency_us} us ({exc.strerror}): it needs root or "
            f"write access to {CPU_LATENCY_DEVICE}"
        ) from None
    try:
        if not stat.S_ISCHR(os.fstat(device).st_mode):  # a file put there is not ours to write
            raise InvalidInputError(f"{CPU_LATENCY_DEVICE} is not a device: no CPU latency held")
        try:
            os.write(device, struct.pack("=i", latency_us))  # a 4-byte write: a binary s32
        except OSError as exc:
            raise InvalidInputError(
                f"CPU latency {latency_us} us refused by {CPU_LATENCY_DEVICE} ({exc.strerror})"
            ) from None
        yield
    finally:
        os.close(device)
