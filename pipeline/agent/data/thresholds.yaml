# Skill-lookup decision rule per text encoder; written by `python -m pipeline.agent.calibration --write`.
clip:
  threshold: 0.95
  margin: 0.0
  verb_check: true
  object_check: true
  calibration:
    strategy: paper's pilot-study value; not calibrated here (CLIP weights are not
      available offline)
minilm:
  threshold: 0.71
  margin: 0.02
  verb_check: true
  object_check: true
  calibration:
    strategy: phrasing set + verb + object + margin
    test_precision: 0.957
    test_recall: 0.775
    calib_precision: 0.981
    calib_recall: 0.777
