# semavoid-footage: the figures of a data=video run (semavoid +recipe=pedestrians): a teacher-vs-student keypoint
# animation of its held-out frames and, optionally, the avoidance of both on one photo with its person polygon.
# semavoid-footage run=outputs/pedestrians/RUN out=docs/ every=4
# The options, their types and defaults are FootageConfig (semavoid/cli/footage.py); --help lists them.
defaults:
  - footage_schema
  - override hydra/help: tool
  - override hydra/job_logging: stderr
  - _self_

hydra:
  help:
    app_name: semavoid-footage
    header: |
      semavoid-footage: the teacher-vs-student animation of a data=video run's held-out frames (and a one-photo check).
        semavoid-footage run=outputs/pedestrians/RUN out=docs/ every=4
        semavoid-footage run=RUN photo=astronaut.png annotations=astronaut_person.json
      run: the run directory (student.pt, video_frames/test, .hydra/config.yaml for the teacher);
      out: the output folder (null: the run directory); name: pedestrians.gif | .webp | .mp4;
      every: every n-th held-out frame; width: frame width (pixels); k: keypoints drawn per frame;
      photo, annotations: one photo and its COCO-format person polygon, measured at its size and at 256 px.
  # nothing is written but the figures
  run:
    dir: .
  output_subdir: null
