# Parameters of the forest_ros nodes, with their defaults. Generated from
# forest_ros/params.py by `python -m forest_ros.write_config`; edit a copy and
# pass it with `ros2 run forest_ros foresight_node --ros-args --params-file F`.
foresight_node:
  ros__parameters:
    model_path: ''
    dlo_model_path: ''
    device: cpu
    steps: 10
    samples: 16
    seed: 0
    direct_strength: -1.0
    sweep_strength: -1.0
    prior_decode: checkpoint
    snap_iou: -1.0
    new_snap_iou: -1.0
    torch_threads: 0
    precision: auto
    max_candidates: 16
    max_pod_candidates: 64
    sync_timeout_s: 5.0
    max_pending: 32
    max_backlog: 64
    max_work: 3200
    max_image_pixels: 4194304
    max_response_mb: 256
    queue_depth: 100
    image_qos: reliable
    service_name: forest/predict_stow
    pod_service_name: forest/predict_pod
    record_path: ''
    overlay_dir: ''
    status_period_s: 2.0
    default_bin_width_m: 0.45
    default_bin_height_m: 0.32
    induct_px_per_m: 400.0
    induct_threshold: 40.0
    item_views: side+dimensions
    induct_side_camera: false
    item_dimensions: false
    fallback: 'off'
    fallback_window: 50
    fallback_min_count: 20
    fallback_confidence: 0.95
    fallback_margin: 0.0
planner_node:
  ros__parameters:
    service_name: forest/predict_stow
    pod_service_name: forest/predict_pod
    positions: 5
    induct_px_per_m: 400.0
    induct_threshold: 40.0
    item_views: side+dimensions
    induct_side_camera: false
    item_dimensions: false
    sweeps: 3
    steps: 2
    samples: 4
    objective: geometric
    confidence_weight: 0.02
    sweep_cost_m: 0.0
    pod_objective: capacity
    pod_confidence_weight: 0.02
    pod_sweep_cost_m: 0.02
    pod_item_width_min_m: 0.015
    pod_item_width_max_m: 0.3
    deadline_s: 5.0
    sync_timeout_s: 5.0
    max_pending: 32
    queue_depth: 10
    plan_grid_px: 64
    choices_path: ''
    value_model_path: ''
bag_replay:
  ros__parameters:
    bag: ''
    rate: 2.0
    wait_for_subscribers: 1
    wait_timeout_s: 30.0
    max_events: 0
    include_post: true
