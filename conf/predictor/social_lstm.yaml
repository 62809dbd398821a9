# DESIGN.md's Social-LSTM (schema: predictor.model.network.ModelConfig); fusion: embed (paper) | weighted | none.
defaults:
  - /schema/predictor/social_lstm
  - _self_

name: social_lstm
fusion: embed
embedding_dim: 64
hidden_dim: 128
grid_size: 4
neighborhood_size: 4.0
dropout: 0.1
log_sigma_min: -6.0
log_sigma_max: 3.0
rho_max: 0.9999
