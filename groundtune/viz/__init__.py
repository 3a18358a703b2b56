"""Side sinks for people: the Rerun live view and the static report.

- ``splane``          s-plane geometry both share: second-order roots, the ±2σ ellipse, the
                      threshold outline, the role colours (pure numpy).
- ``rerun_entities``  what the live view logs where: entity paths, timelines, layout, rows
                      (pure numpy, no rerun).
- ``rerun_blueprint`` the viewer layout, declared once.
- ``rerun_scene``     the sink's state, static scene (axes, legend, open-loop and target
                      poles, threshold region) and the helpers its logging methods share.
- ``rerun_maneuver``  the sink's per-maneuver logging: signals, poles with ±2σ contours, the
                      nominal path, θ, τ and γ with ±2σ.
- ``rerun_live``      the sink's gains (±2σ) and live estimate (live poles and metrics).
- ``rerun_sink``      :class:`~groundtune.viz.rerun_sink.RerunSink`, the live view of a tuning
                      session (s-plane pole migration, signals, θ/τ/γ/gain estimates with ±2σ),
                      made of the three above plus the recording (file, native or web viewer).
                      It and ``rerun_blueprint`` are the only modules that import ``rerun``,
                      lazily: importing this package never loads rerun.
- ``web_viewer``      ``rerun --serve-web`` on 127.0.0.1 as a child process (start, wait, stop).
- ``report_data``     a journal -> :class:`~groundtune.viz.report_data.ReportData` (through
                      ``session.history``, the rebuilt session machine).
- ``report_figures``  the paper's Figs. 4-8 (matplotlib, imported lazily).
- ``report``          PNG files and the HTML page of a session.
"""
