"""Gain schedules from a notebook: ``vfcert.schedule.gains_at(p_d, DIR)`` and :class:`Schedule`.

The names of :mod:`vfcert.certify.region.schedule`, where the octree is built and every leaf verified.
"""

from vfcert.certify.region.schedule import Schedule, ScheduledGains, gains_at, run_schedule, schedule_spec

__all__ = ["Schedule", "ScheduledGains", "gains_at", "run_schedule", "schedule_spec"]
