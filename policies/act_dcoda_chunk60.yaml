# LeRobot ACT with the D-CODA paper's hyperparameters (paper Table "ACT hyperparameters"):
# lr 1e-5, batch 16, 4 encoder / 7 decoder layers, feedforward 3200, hidden 512, 8 heads,
# KL weight 100, dropout 0.1; chunk 60 (the paper's choice for Dual Push Buttons and Bimanual Straighten Rope).
# Inputs: the two wrist cameras and the joint state, listed explicitly so that wrist depth maps
# and the front camera in gym_dcoda datasets are not fed to ACT (its ResNet wants 3 channels).
# ResNet18 from scratch: nothing is downloaded (offline-safe, also at evaluation time).
#
#   lerobot-train --config_path=policies/act_dcoda_chunk60.yaml \
#       --dataset.repo_id=local/lift_ball --dataset.root=outputs/lift_ball \
#       --output_dir=outputs/train/act_lift_ball [--policy.device=cpu] [--steps=N]
#
# ALOHA-named datasets: rename the image keys to observation.images.cam_left_wrist / cam_right_wrist.
batch_size: 16
num_workers: 2
policy:
  type: act
  device: cuda
  push_to_hub: false
  chunk_size: 60
  n_action_steps: 60
  dim_model: 512
  n_heads: 8
  dim_feedforward: 3200
  n_encoder_layers: 4
  n_decoder_layers: 7
  kl_weight: 100.0
  dropout: 0.1
  optimizer_lr: 1.0e-05
  optimizer_lr_backbone: 1.0e-05
  vision_backbone: resnet18
  pretrained_backbone_weights: null
  input_features:
    observation.images.left_wrist: {type: VISUAL, shape: [3, 128, 128]}
    observation.images.right_wrist: {type: VISUAL, shape: [3, 128, 128]}
    observation.state: {type: STATE, shape: [14]}
  output_features:
    action: {type: ACTION, shape: [14]}
wandb:
  enable: false
