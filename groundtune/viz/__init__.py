"""Side sinks for people: the Rerun live view and the static report.

- ``rerun_sink``  :class:`~groundtune.viz.rerun_sink.RerunSink`, the live view of a tuning
  session (s-plane pole migration, signals, θ/τ/γ/gain estimates with ±2σ). It is the only
  module of groundtune that imports ``rerun``, lazily, in ``RerunSink.open``: importing this
  package never loads rerun.
- ``web_viewer``  ``rerun --serve-web`` on 127.0.0.1 as a child process (start, wait, stop).
- ``report``      static figures and an HTML page of a session (matplotlib, imported lazily).
"""
