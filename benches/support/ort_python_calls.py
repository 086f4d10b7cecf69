"""Python onnxruntime's side of the batch-1 comparison (issue 15 item 5):
N calls of the model at batch 1 after 20 warm-up calls, with the library's
default session settings (one intra-op and one inter-op thread, sequential,
every graph optimisation). scripts/bench_instructions.sh (PARTS=pyort) runs
it under callgrind twice and differences the counts; run alone it prints
the thread CPU time per call.

    python benches/support/ort_python_calls.py MODEL.onnx N"""
import sys
import time

import numpy as np
import onnxruntime as ort
path, n = sys.argv[1], int(sys.argv[2])
o = ort.SessionOptions(); o.intra_op_num_threads = 1; o.inter_op_num_threads = 1
o.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
o.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
s = ort.InferenceSession(path, o, providers=["CPUExecutionProvider"])
rng = np.random.default_rng(0)
feed = {}
for i in s.get_inputs():
    shape = [1 if not isinstance(d, int) else d for d in i.shape]
    feed[i.name] = rng.random(shape, dtype=np.float32)
for _ in range(20):
    s.run(None, feed)
t = time.thread_time()
for _ in range(n):
    s.run(None, feed)
print(f"python ort batch 1: {(time.thread_time() - t) / n * 1e6:.1f} us thread CPU per call over {n}")
