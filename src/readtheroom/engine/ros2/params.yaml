# readtheroom's ROS parameters at their defaults (generated from the declarations:
# python -m readtheroom.engine.ros2.reference yaml). Keep the lines you change:
#   readtheroom ros2 run --ros-args --params-file params.yaml
# Parameters of plug-ins other than the chosen --vlm / --pose are ignored.
/**:
  ros__parameters:
    rgb_topic: "/zed/zed_node/rgb/image_rect_color/compressed"  # camera topic (remappable with -r as well)
    rgb_format: "auto"  # auto: CompressedImage if rgb_topic ends in /compressed, else Image
    depth_topic: "/zed/zed_node/depth/depth_registered"  # depth Image, 32FC1 m or 16UC1 mm; '' for none
    twist_topic: "/cmd_vel"  # geometry_msgs/Twist velocity commands; '' for none
    decision_topic: "/readtheroom/decision"  # decisions as std_msgs/String JSON
    image_topic: "/readtheroom/annotated"  # annotated rgb8 Image; '' for none
    typed_decision_topic: "/readtheroom/decisions"  # decisions as readtheroom_msgs/Decision; '' for none
    call_status_topic: "/readtheroom/call_status"  # Stage II outcomes as readtheroom_msgs/CallStatus; '' for none
    trigger_topic: "/readtheroom/triggers"  # Stage I events as readtheroom_msgs/Trigger; '' for none
    hri_topics: true  # publish ROS4HRI /humans/persons/... (hri_msgs)
    zed_topic: ""  # zed_msgs/ObjectsStamped skeletons to use instead of pose on the images (the ZED wrapper's: /zed/zed_node/body_trk/skeletons); '' for none
    reliable: false  # subscribe RELIABLE, queue 100, instead of best effort, 5
    keypoint_source: "auto"  # people from: pose (on the images), zed (zed_topic), hri (ROS4HRI /humans/bodies/<id>/skeleton2d); auto: zed if zed_topic is set, else pose
    fps: 0.0  # camera rate; 0 measures it from the first 8 stamps
    max_wait_s: 0.3  # how long an RGB waits for its depth
    close_timeout_s: 120.0  # how long the drain waits for Stage II
    poll_hz: 10.0  # how often ready answers are collected
    diagnostics_hz: 1.0  # /diagnostics rate; 0 for none
    out: ""  # folder for clips/ and decisions.jsonl; '' for none
    detector: "geometric"  # gaze-shift detector: a registered name or a .skops file
    pose: "mediapipe"  # pose backend
    keypoints: ""  # precomputed keypoints Parquet (replaces pose); '' for none
    pose_width: 640  # width pose runs at, px, aspect kept (0: the frame's own size)
    pose_fps: -1.0  # rate pose runs at, Hz (-1: the detector's grid, trigger.fps; 0: every frame)
    body_fps: -1.0  # rate the whole body runs at, Hz, carried by the face mesh between (-1: the default, 3 Hz with the face mesh (mediapipe), else every pose frame; 0: every pose frame)
    vlm: "heuristic"  # VLM backend
    strategy: "consistency"  # prompting strategy
    prompts: "paper"  # prompt set name (paper, explicit) or folder
    k: 5  # samples per analysis (the paper's K)
    temperature: 0.7  # VLM sampling temperature
    eta: 0.3  # defer (Probe) when u_SC > eta (0.3: the paper's 4+/5 rule)
    seed: 0  # sampling seed
    cache: ""  # response cache file; '' for OUT/cache.sqlite or none
    cache_mode: "use"  # response cache mode
    blur_bystanders: false  # blur faces of non-focal people in clips
    policy: "prompt"  # decision policy
    gate: "preamble"  # the decision layer's VLM call gate
    decision_model: ""  # decision_model.json from `eval policies`; '' for none
    pad_s: 2.0  # clip padding before and after the window
    proxemic_s: 2.0  # clip length after a proxemic entry
    trigger:
      window_s: 2.0  # Stage I: scored window length (the detector's)
      near_m: 1.2  # Stage I: proxemic entry distance (Hall's personal zone)
      far_m: 4.0  # Stage I: people beyond this for a whole window are not scored
      merge_s: 1.0  # Stage I: triggers of one person closer than this are one event
      threshold: 0.5  # Stage I: detector probability that makes a gaze trigger
      fps: 15.0  # Stage I: the detector's time grid
      min_conf: 0.0  # Stage I: keypoints under this confidence count as missing
      min_valid_frac: 0.5  # Stage I: valid fraction a feature needs in a window
      max_gap_s: 0.3  # Stage I: samples further apart are not interpolated
      hysteresis_m: 0.15  # Stage I: a proxemic entry re-arms beyond near_m + this
      settle_s: 0.6  # Stage I: head features of a track's first seconds count as missing
    vlm_options:
      gemini:
        timeout_s: 120.0  # gemini: per-request timeout (s)
        retries: 4  # gemini: retries after 429 / 5xx / timeout
        retry_initial_delay_s: 1.0  # gemini: first retry delay, doubling (s)
        retry_after_max_s: 60.0  # gemini: longest wait a 429 / 503 Retry-After header may ask for (s)
        max_concurrency: 8  # gemini: requests in flight at once
        structured: "auto"  # gemini: JSON-schema answers for analyses (auto: probe the server once, else text)
        model: "gemini-2.5-flash"  # gemini: Gemini model name
        sample_mode: "concurrent"  # gemini: K samples as K requests or one candidate_count=K
      heuristic:
        model: "keypoint-cues-v2"  # heuristic: name recorded with its answers
      openai:
        timeout_s: 120.0  # openai: per-request timeout (s)
        retries: 4  # openai: retries after 429 / 5xx / timeout
        retry_initial_delay_s: 1.0  # openai: first retry delay, doubling (s)
        retry_after_max_s: 60.0  # openai: longest wait a 429 / 503 Retry-After header may ask for (s)
        max_concurrency: 8  # openai: requests in flight at once
        structured: "auto"  # openai: JSON-schema answers for analyses (auto: probe the server once, else text)
        model: "Qwen/Qwen2.5-VL-7B-Instruct"  # openai: model name the server serves
        video_mode: "video"  # openai: the clip as one video_url or as image frames
        n_mode: "concurrent"  # openai: K samples as n=K or K requests
        frames_fps: 2.0  # openai: frame rate of video_mode=frames (fps)
        max_frames: 16  # openai: most frames sent with video_mode=frames
    pose_options:
      mediapipe:
        detect_every: 5  # mediapipe: frames between face-detector runs
        max_people: 8  # mediapipe: most people tracked at once
        min_face_score: 0.6  # mediapipe: face detection threshold (litert runtime; the graph's is always 0.6)
        min_pose_score: 0.5  # mediapipe: BlazePose detection / presence / tracking threshold
        min_keypoint_conf: 0.0  # mediapipe: visibility below which a keypoint is dropped
        num_threads: 2  # mediapipe: worker threads
        max_lost_frames: 30  # mediapipe: frames a hidden person keeps their track id
        depth_radius_px: 8.0  # mediapipe: depth sampling radius (px)
        runtime: "graph"  # mediapipe: how each follower runs BlazePose: graph (MediaPipe's PoseLandmarker) or litert (the two models through ai-edge-litert, without the graph)
      precomputed:
        depth_radius_px: 8.0  # precomputed: depth sampling radius (px)
      rtmlib:
        mode: "balanced"  # rtmlib: rtmlib model size
        device: "cpu"  # rtmlib: onnxruntime device
        min_keypoint_conf: 0.3  # rtmlib: confidence below which a keypoint is dropped
        max_lost_frames: 30  # rtmlib: frames a hidden person keeps their track id
        depth_radius_px: 8.0  # rtmlib: depth sampling radius (px)
      ultralytics:
        tracker: "bytetrack.yaml"  # ultralytics: ultralytics tracker yaml
        conf: 0.25  # ultralytics: detection threshold
        imgsz: 640  # ultralytics: model input size (px)
        device: "cpu"  # ultralytics: torch device
        min_keypoint_conf: 0.3  # ultralytics: confidence below which a keypoint is dropped
        depth_radius_px: 8.0  # ultralytics: depth sampling radius (px)
      zed:
        depth_radius_px: 8.0  # zed: depth sampling radius (px)
