# CrowdNav's circle crossing: humans start on a circle and walk to the opposite point.
defaults:
  - base
  - _self_

scenario: circle_crossing
