#!/usr/bin/env python3
"""Convert MediaPipe BlazePose's TFLite models to ONNX for `crates/person`.

Source: the PyPI wheel mediapipe==0.10.21 (Apache-2.0, Google LLC):
  mediapipe/modules/pose_detection/pose_detection.tflite     (person detector)
  mediapipe/modules/pose_landmark/pose_landmark_full.tflite  (33 keypoints + mask)

The converter knows exactly the operators these two graphs use. Every constant
(fp16 weights behind DEQUANTIZE, sparse weights behind DENSIFY) is read as fp32
from the LiteRT interpreter after one run with all tensors preserved and the
default delegates off, so DEQUANTIZE and DENSIFY become plain initialisers.
Activations are NCHW inside the ONNX graph; inputs and outputs keep TFLite's NHWC
shapes, so the graph's contract is the TFLite model's. The script then checks the
ONNX graph against LiteRT on random inputs and refuses to write a model that
disagrees by more than 5e-4 of an output's range (5e-3 for the mask logits).

Usage (needs `pip install tflite==2.18.0 ai-edge-litert onnx onnxruntime numpy`):
  scripts/blazepose_to_onnx.py --wheel mediapipe-0.10.21-*.whl --out assets/person
"""
import argparse
import hashlib
import os
import sys
import tempfile
import zipfile

import numpy as np
import onnx
import tflite
from onnx import TensorProto, helper, numpy_helper

MODELS = {
    "pose_detection": "mediapipe/modules/pose_detection/pose_detection.tflite",
    "pose_landmark_full": "mediapipe/modules/pose_landmark/pose_landmark_full.tflite",
}
OP_NAMES = {v: k for k, v in tflite.BuiltinOperator.__dict__.items() if not k.startswith("_")}
NHWC_TO_NCHW = [0, 3, 1, 2]
NCHW_TO_NHWC = [0, 2, 3, 1]


def constants_from_litert(path, graph):
    """Every tensor that does not depend on the input, as fp32 (name → array)."""
    from ai_edge_litert.interpreter import Interpreter, OpResolverType

    interp = Interpreter(
        model_path=path,
        experimental_preserve_all_tensors=True,
        experimental_op_resolver_type=OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES,
    )
    interp.allocate_tensors()
    detail = interp.get_input_details()[0]
    interp.set_tensor(detail["index"], np.zeros(detail["shape"], np.float32))
    interp.invoke()
    values = {}
    for i in range(graph.TensorsLength()):
        try:
            values[i] = np.array(interp.get_tensor(i))
        except ValueError:
            pass
    return values


class Converter:
    def __init__(self, model, graph, values):
        self.model, self.g, self.values = model, graph, values
        self.nodes, self.inits = [], []
        self.nchw = set()  # tensors held NCHW in the ONNX graph
        self.const = set()  # tensors whose value is known before the input arrives
        self.count = 0
        self.find_constants()

    def name(self, i):
        return "t%d" % i

    def shape(self, i):
        return [int(d) for d in self.g.Tensors(i).ShapeAsNumpy()]

    def fresh(self, stem):
        self.count += 1
        return "%s_%d" % (stem, self.count)

    def find_constants(self):
        inputs = {self.g.Inputs(i) for i in range(self.g.InputsLength())}
        live = set(inputs)
        for k in range(self.g.OperatorsLength()):
            op = self.g.Operators(k)
            ins = [op.Inputs(j) for j in range(op.InputsLength()) if op.Inputs(j) >= 0]
            if any(i in live for i in ins):
                live.update(op.Outputs(j) for j in range(op.OutputsLength()))
        for i in range(self.g.TensorsLength()):
            if i not in live and i in self.values:
                self.const.add(i)

    def init(self, array, stem):
        name = self.fresh(stem)
        self.inits.append(numpy_helper.from_array(np.ascontiguousarray(array), name))
        return name

    def value(self, i):
        v = self.values[i]
        return v.astype(np.float32) if v.dtype in (np.float16, np.float64) else v

    def activation(self, out, fused, name):
        """Appends the fused activation after a node that wrote `name`; returns `out`."""
        if fused == tflite.ActivationFunctionType.NONE:
            self.nodes[-1].output[0] = out
        elif fused == tflite.ActivationFunctionType.RELU:
            self.nodes.append(helper.make_node("Relu", [name], [out]))
        elif fused == tflite.ActivationFunctionType.RELU6:
            lo, hi = self.init(np.float32(0), "lo"), self.init(np.float32(6), "hi")
            self.nodes.append(helper.make_node("Clip", [name, lo, hi], [out]))
        else:
            raise SystemExit("unsupported fused activation %d" % fused)

    def options(self, op, cls):
        o = cls()
        table = op.BuiltinOptions()
        o.Init(table.Bytes, table.Pos)
        return o

    def same_pads(self, in_hw, k_hw, s_hw, d_hw, padding):
        if padding == tflite.Padding.VALID:
            return [0, 0, 0, 0]
        pads_begin, pads_end = [], []
        for n, k, s, d in zip(in_hw, k_hw, s_hw, d_hw):
            eff = (k - 1) * d + 1
            out = (n + s - 1) // s
            total = max((out - 1) * s + eff - n, 0)
            pads_begin.append(total // 2)
            pads_end.append(total - total // 2)
        return pads_begin + pads_end

    def conv(self, op, depthwise):
        x, w, b, y = op.Inputs(0), op.Inputs(1), op.Inputs(2), op.Outputs(0)
        weight = self.value(w)  # [O, KH, KW, I] or [1, KH, KW, C·m]
        if depthwise:
            o = self.options(op, tflite.DepthwiseConv2DOptions)
            weight = np.transpose(weight, [3, 0, 1, 2])  # [C·m, 1, KH, KW]
            group = self.shape(x)[3]
        else:
            o = self.options(op, tflite.Conv2DOptions)
            weight = np.transpose(weight, [0, 3, 1, 2])
            group = 1
        kh, kw = weight.shape[2], weight.shape[3]
        strides = [o.StrideH(), o.StrideW()]
        dil = [o.DilationHFactor(), o.DilationWFactor()]
        pads = self.same_pads(self.shape(x)[1:3], [kh, kw], strides, dil, o.Padding())
        inputs = [self.name(x), self.init(weight, "w")]
        if b >= 0:
            inputs.append(self.init(self.value(b), "b"))
        raw = self.fresh("conv")
        self.nodes.append(
            helper.make_node(
                "Conv", inputs, [raw], strides=strides, dilations=dil, pads=pads,
                group=group, kernel_shape=[kh, kw],
            )
        )
        self.activation(self.name(y), o.FusedActivationFunction(), raw)
        self.nchw.add(y)

    def operand(self, i, nchw):
        """Input `i` as the node reading it needs it (a constant permuted to NCHW)."""
        if i in self.const:
            v = self.value(i)
            if nchw and v.ndim == 4:
                v = np.transpose(v, NHWC_TO_NCHW)
            return self.init(v, "c")
        if nchw and i not in self.nchw and len(self.shape(i)) == 4:
            raise SystemExit("operand %d expected NCHW" % i)
        return self.name(i)

    def add(self, op):
        a, b, y = op.Inputs(0), op.Inputs(1), op.Outputs(0)
        nchw = a in self.nchw or b in self.nchw
        o = self.options(op, tflite.AddOptions)
        raw = self.fresh("add")
        self.nodes.append(
            helper.make_node("Add", [self.operand(a, nchw), self.operand(b, nchw)], [raw])
        )
        self.activation(self.name(y), o.FusedActivationFunction(), raw)
        if nchw:
            self.nchw.add(y)

    def pad(self, op):
        x, p, y = op.Inputs(0), op.Inputs(1), op.Outputs(0)
        pads = self.value(p).astype(np.int64)  # [4, 2] in NHWC order
        pads = pads[NHWC_TO_NCHW]
        onnx_pads = np.concatenate([pads[:, 0], pads[:, 1]]).astype(np.int64)
        self.nodes.append(
            helper.make_node("Pad", [self.name(x), self.init(onnx_pads, "pads")], [self.name(y)])
        )
        self.nchw.add(y)

    def max_pool(self, op):
        x, y = op.Inputs(0), op.Outputs(0)
        o = self.options(op, tflite.Pool2DOptions)
        k = [o.FilterHeight(), o.FilterWidth()]
        s = [o.StrideH(), o.StrideW()]
        pads = self.same_pads(self.shape(x)[1:3], k, s, [1, 1], o.Padding())
        raw = self.fresh("pool")
        self.nodes.append(
            helper.make_node("MaxPool", [self.name(x)], [raw], kernel_shape=k, strides=s, pads=pads)
        )
        self.activation(self.name(y), o.FusedActivationFunction(), raw)
        self.nchw.add(y)

    def resize(self, op):
        x, y = op.Inputs(0), op.Outputs(0)
        o = self.options(op, tflite.ResizeBilinearOptions)
        if o.AlignCorners():
            mode = "align_corners"
        elif o.HalfPixelCenters():
            mode = "half_pixel"
        else:
            mode = "asymmetric"
        n, h, w, c = self.shape(y)
        sizes = self.init(np.array([n, c, h, w], np.int64), "sizes")
        self.nodes.append(
            helper.make_node(
                "Resize", [self.name(x), "", "", sizes], [self.name(y)], mode="linear",
                coordinate_transformation_mode=mode,
            )
        )
        self.nchw.add(y)

    def depth_to_space(self, op):
        x, y = op.Inputs(0), op.Outputs(0)
        o = self.options(op, tflite.DepthToSpaceOptions)
        self.nodes.append(
            helper.make_node(
                "DepthToSpace", [self.name(x)], [self.name(y)], blocksize=o.BlockSize(), mode="DCR"
            )
        )
        self.nchw.add(y)

    def to_nhwc(self, i):
        if i not in self.nchw:
            return self.name(i)
        out = self.fresh("nhwc")
        self.nodes.append(helper.make_node("Transpose", [self.name(i)], [out], perm=NCHW_TO_NHWC))
        return out

    def reshape(self, op):
        x, y = op.Inputs(0), op.Outputs(0)
        shape = self.init(np.array(self.shape(y), np.int64), "shape")
        self.nodes.append(helper.make_node("Reshape", [self.to_nhwc(x), shape], [self.name(y)]))

    def concat(self, op):
        o = self.options(op, tflite.ConcatenationOptions)
        ins = [op.Inputs(j) for j in range(op.InputsLength())]
        if any(i in self.nchw for i in ins):
            raise SystemExit("concatenation of NCHW tensors is not handled")
        y = op.Outputs(0)
        self.nodes.append(
            helper.make_node("Concat", [self.operand(i, False) for i in ins], [self.name(y)], axis=o.Axis())
        )
        self.activation(self.name(y), o.FusedActivationFunction(), self.name(y))

    def logistic(self, op):
        x, y = op.Inputs(0), op.Outputs(0)
        self.nodes.append(helper.make_node("Sigmoid", [self.name(x)], [self.name(y)]))
        if x in self.nchw:
            self.nchw.add(y)

    def convert(self):
        gi = self.g.Inputs(0)
        n, h, w, c = self.shape(gi)
        self.nodes.append(helper.make_node("Transpose", ["input"], [self.name(gi)], perm=NHWC_TO_NCHW))
        self.nchw.add(gi)
        for k in range(self.g.OperatorsLength()):
            op = self.g.Operators(k)
            oc = self.model.OperatorCodes(op.OpcodeIndex())
            code = OP_NAMES[max(oc.BuiltinCode(), oc.DeprecatedBuiltinCode())]
            if op.Outputs(0) in self.const:
                continue  # DEQUANTIZE, DENSIFY: folded
            handler = {
                "CONV_2D": lambda o: self.conv(o, False),
                "DEPTHWISE_CONV_2D": lambda o: self.conv(o, True),
                "ADD": self.add,
                "PAD": self.pad,
                "MAX_POOL_2D": self.max_pool,
                "RESIZE_BILINEAR": self.resize,
                "DEPTH_TO_SPACE": self.depth_to_space,
                "RESHAPE": self.reshape,
                "CONCATENATION": self.concat,
                "LOGISTIC": self.logistic,
            }.get(code)
            if handler is None:
                raise SystemExit("operator %s is not handled" % code)
            handler(op)
        outputs = []
        for j in range(self.g.OutputsLength()):
            t = self.g.Outputs(j)
            name = "output_%d" % j
            self.nodes.append(helper.make_node("Identity", [self.to_nhwc(t)], [name]))
            outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, self.shape(t)))
        graph = helper.make_graph(
            self.nodes, "blazepose", [helper.make_tensor_value_info("input", TensorProto.FLOAT, [n, h, w, c])],
            outputs, self.inits,
        )
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
        model.ir_version = 8
        onnx.checker.check_model(model)
        return model


def smooth_input(rng, shape):
    """An image-like input in [-1, 1]: an 8×8 random field upsampled, plus noise."""
    n, h, w, c = shape
    coarse = rng.uniform(-1, 1, (n, 8, 8, c))
    ys = np.linspace(0, 7, h)
    xs = np.linspace(0, 7, w)
    y0, x0 = np.minimum(ys.astype(int), 6), np.minimum(xs.astype(int), 6)
    fy, fx = (ys - y0)[None, :, None, None], (xs - x0)[None, None, :, None]
    a = coarse[:, y0][:, :, x0]
    b = coarse[:, y0][:, :, x0 + 1]
    cc = coarse[:, y0 + 1][:, :, x0]
    d = coarse[:, y0 + 1][:, :, x0 + 1]
    img = (a * (1 - fx) + b * fx) * (1 - fy) + (cc * (1 - fx) + d * fx) * fy
    img += rng.normal(0, 0.05, img.shape)
    return np.clip(img, -1, 1).astype(np.float32)


def tolerance(shape):
    """Keypoints, scores and heatmaps: 5e-4. The segmentation logits ([1, H, W, 1])
    are sums of large terms of both signs, where summation order alone moves them by
    ~1e-3 of their range: 5e-3 (the mask is their sign)."""
    return 5e-3 if len(shape) == 4 and shape[-1] == 1 else 5e-4


def check_against_litert(tflite_path, onnx_bytes, seed=0):
    """Largest difference of any output over three image-like inputs, relative to
    that output's largest magnitude (at least 1) and to its tolerance: ≤ 1 passes."""
    import onnxruntime as ort
    from ai_edge_litert.interpreter import Interpreter, OpResolverType

    interp = Interpreter(
        model_path=tflite_path,
        experimental_op_resolver_type=OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES,
    )
    interp.allocate_tensors()
    detail = interp.get_input_details()[0]
    outs = sorted(interp.get_output_details(), key=lambda d: d["index"])
    sess = ort.InferenceSession(onnx_bytes, providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(3):
        x = smooth_input(rng, detail["shape"])
        interp.set_tensor(detail["index"], x)
        interp.invoke()
        got = sess.run(None, {"input": x})
        ref = {d["name"]: interp.get_tensor(d["index"]) for d in outs}
        graph_outs = [o.name for o in sess.get_outputs()]
        for name, value in zip(graph_outs, got):
            j = int(name.split("_")[1])
            want = ref[tflite_output_names[j]]
            scale = max(1.0, float(np.max(np.abs(want))))
            err = float(np.max(np.abs(value - want))) / scale
            worst = max(worst, err / tolerance(want.shape))
    return worst


tflite_output_names = []


def convert_one(wheel, member, out_path):
    global tflite_output_names
    with zipfile.ZipFile(wheel) as z, tempfile.TemporaryDirectory() as tmp:
        path = z.extract(member, tmp)
        buf = open(path, "rb").read()
        model = tflite.Model.GetRootAsModel(buf, 0)
        graph = model.Subgraphs(0)
        tflite_output_names = [graph.Tensors(graph.Outputs(j)).Name().decode() for j in range(graph.OutputsLength())]
        values = constants_from_litert(path, graph)
        onnx_model = Converter(model, graph, values).convert()
        data = onnx_model.SerializeToString()
        worst = check_against_litert(path, data)
        print("%s: %d nodes, ONNX against LiteRT: %.2f of the tolerance" % (member, len(onnx_model.graph.node), worst))
        if worst > 1.0:
            raise SystemExit("%s: the ONNX graph disagrees with LiteRT (%.2f× the tolerance)" % (member, worst))
        tmp_out = out_path + ".tmp"
        with open(tmp_out, "wb") as f:
            f.write(data)
        os.replace(tmp_out, out_path)
        return hashlib.sha256(buf).hexdigest(), hashlib.sha256(data).hexdigest()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--wheel", required=True, help="mediapipe-0.10.21 wheel")
    ap.add_argument("--out", required=True, help="folder to write the .onnx files into")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    for stem, member in MODELS.items():
        src, dst = convert_one(args.wheel, member, os.path.join(args.out, stem + ".onnx"))
        print("  source sha256 %s\n  onnx   sha256 %s" % (src, dst))


if __name__ == "__main__":
    sys.exit(main())
