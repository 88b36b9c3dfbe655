# Operating points of the control study, by name: `hwm study control --points NAME` runs every
# speed x unbalance of a set.  Spin-ups by thesis eq. (2.28) to each speed (rpm) with each
# unbalance (kg at the drum radius).  A set's role says what it may be used for; a held-out set
# is declared here, and committed, before it is run, and is run once to judge a fixed design.
study:
  role: tuning
  note: the control study's default grid (issue 5; issue 13's study points)
  speeds_rpm: [600, 800, 1000, 1200]
  unbalances_kg: [0.62, 1.0]
tuning_extra:
  role: tuning
  note: added by the third session to tune adaptive_scheduled
  speeds_rpm: [700, 1100]
  unbalances_kg: [0.8, 1.3]
tuning_load_range:
  role: tuning
  note: added by the fourth session, a lighter and a heavier load than any tuned on before
  speeds_rpm: [750, 1150]
  unbalances_kg: [0.35, 1.7]
heldout_seen:
  role: seen
  note: the third session's held-out points; the fourth session looked at their failures, so they judge nothing now
  speeds_rpm: [650, 900, 1300]
  unbalances_kg: [0.45, 1.15, 1.5]
heldout_fresh:
  role: heldout
  note: declared by the fourth session before its design was judged; speeds and masses used nowhere before
  speeds_rpm: [680, 950, 1250]
  unbalances_kg: [0.4, 0.7, 1.1, 1.6]
