"""The flight log: what a flight recorded, and the tools that read it back.

* :mod:`.recorder`: writes the MAVProxy-compatible ``.tlog`` and the JSON-lines sidecar
  (``.jsonl``: sent frames' causes, control steps, flight inputs and decisions) as they happen.
* :mod:`.tlog`: fast CRC-checked scanner of a tlog, the sidecar reader, which file a folder means.
* :mod:`.linkbudget`: ``companion link-budget``: frames, bytes, setpoint rates, radio load.
* :mod:`.replay`: ``companion replay``: the paper's figures, a UDP re-stream (commands held back
  unless ``--allow-commands``) and ``--verify``, implemented in :mod:`.replay_verify`.

Nothing here imports the flight loop (``companion.app``); ``replay --verify`` reaches the flight
core (``companion.flight``) only to re-run recorded inputs.
"""
