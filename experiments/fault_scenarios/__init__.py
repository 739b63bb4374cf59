"""Fault-injection scenarios: declarative files (a catalogue ships in
``catalogue/``; users add their own), each run on the four processes in
lockstep with an expected reaction and a pass criterion
(docs/fault_scenarios.md). ``v15 faults [NAME...]`` runs them."""
