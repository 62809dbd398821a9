# CrowdNav's square crossing: humans cross a 10 m square from one side to the other.
defaults:
  - base
  - _self_

scenario: square_crossing
