# semavoid-export: a trained student as plain weights (.pth, .safetensors, .json beside them) and as ONNX checked
# against PyTorch with onnxruntime.
# semavoid-export checkpoint=outputs/demo/RUN/checkpoints/last.ckpt out=exported/student [onnx=false]
# The options, their types and defaults are ExportConfig (semavoid/cli/export.py); --help lists them.
defaults:
  - export_schema
  - override hydra/help: tool
  - override hydra/job_logging: stderr
  - _self_

hydra:
  help:
    app_name: semavoid-export
    header: |
      semavoid-export: a trained student as plain weights and ONNX.
        semavoid-export checkpoint=outputs/demo/RUN/checkpoints/last.ckpt out=exported/student
        semavoid-export checkpoint=student.pt out=exported/student onnx=false
      checkpoint: a training checkpoint, an exported student (.pt/.pth/.safetensors) or a weight name (demo-student);
      detector: the architecture when the file does not say it (a name, or {name: tiny_cnn, width: 8});
      height, width: the size of the ONNX parity check (rounded to the detector's stride).
  # nothing is written but the exported files
  run:
    dir: .
  output_subdir: null
