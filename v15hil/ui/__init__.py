"""The operator interface as a local web page (``v15 ui``, docs/ui.md): the
original X-Windows panels - Dialogue, Home, Status, F/T sensor, hand
controller, Graphics, Sound, the Controller and Path Planner rows - served
on 127.0.0.1 and connected to a run over Zenoh.

- :mod:`v15hil.ui.bridge`: the Zenoh side (attach to a run, or start one),
  what the page shows, the requests it sends;
- :mod:`v15hil.ui.operator`: every operator command checked with the
  processes' own validation before a request leaves;
- :mod:`v15hil.ui.server`: the HTTP / WebSocket server and its access rules;
- ``static/``: the page, its script, its plots and its style (no external
  resource: it works offline).
"""

__all__: list[str] = []
