"""The Zenoh bus.

* :mod:`loadcam.bus.topics` — the one table of topics, ``key_for``/``parse_key``, the codec;
* :mod:`loadcam.bus.session` — ``open_session(bus_cfg)``, :class:`~loadcam.bus.session.Bus`
  (publish, latest-value slots, bounded queues, queryables, counters), ``add_bus_arguments``;
* :mod:`loadcam.bus.monitor` — ``loadcam monitor`` (ground table, ``--json``, ``--record``,
  ``--replay``);
* :mod:`loadcam.bus.security` — the secured ground link's Zenoh configuration (deployment;
  the ``loadcam gateway`` command is :mod:`loadcam.gateway`).

``loadcam tune`` is :mod:`loadcam.tune` (it uses the bus, the capture sources and the
tracker, so it sits above all three).
"""
