"""The Zenoh bus.

* :mod:`loadcam.bus.topics` — the one table of topics, ``key_for``/``parse_key``, the codec;
* :mod:`loadcam.bus.session` — ``open_session(bus_cfg)``, :class:`~loadcam.bus.session.Bus`
  (publish, latest-value slots, bounded queues, queryables, counters), ``add_bus_arguments``;
* :mod:`loadcam.bus.monitor` — ``loadcam monitor`` (ground table, ``--json``, ``--record``,
  ``--replay``);
* :mod:`loadcam.bus.tune` — ``loadcam tune`` (the command: YAML save, online apply; the HSV
  maths is :mod:`loadcam.detect.tuning`);
* :mod:`loadcam.bus.security` — the secured ground link (deployment).
"""
