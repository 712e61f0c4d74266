#!/usr/bin/env python3
"""Export a DINO / DinoV2 ViT to ONNX in semmap's layout, with its model spec beside it.

For users who have PyTorch and the weights at hand (this cannot run in semmap's CI: no weights there).
Works with the official facebookresearch models (DinoV2 ViT-S/B/L/G /14, with or without registers;
DINO v1 ViT-S/8, ViT-S/16, ViT-B/8, ViT-B/16), loaded through torch.hub from a local clone or the hub:

    python onnx/export_vit.py --hub facebookresearch/dinov2 --name dinov2_vitb14_reg \
        --match-layer 9 --align-layer 11 --out dinov2_vitb14_reg.onnx
    python onnx/export_vit.py --hub /path/to/dino --source local --name dino_vits8 --out dino_vits8.onnx

Outputs (the names the spec refers to):
  keys<M>  [B, T, C]  key projection of block M (heads concatenated), after norm1, for matching
  keys<A>  [B, T, C]  the same for block A, for alignment
  attn<A>  [B, heads, T, T]  attention probabilities of block A (CLS row = saliency)
  tokens   [B, T, C]  final normed tokens
with T = prefix + (H/p)·(W/p), prefix = 1 (CLS) + registers. Height and width are dynamic (the position
embedding is interpolated by the model's own token preparation). Then:

    semmap matches A.obj B.obj --model dinov2_vitb14_reg.onnx      # finds dinov2_vitb14_reg.json
"""
import argparse
import json
import pathlib

import torch


class Features(torch.nn.Module):
    def __init__(self, vit, match_layer, align_layer):
        super().__init__()
        self.vit, self.m, self.a = vit, match_layer, align_layer

    def tokens_in(self, x):
        if hasattr(self.vit, "prepare_tokens_with_masks"):  # DinoV2
            return self.vit.prepare_tokens_with_masks(x)
        return self.vit.prepare_tokens(x)  # DINO v1

    def forward(self, x):
        t = self.tokens_in(x)
        out = {}
        for i, blk in enumerate(self.vit.blocks):
            if i in (self.m, self.a):
                attn = blk.attn
                h = attn.num_heads
                b, n, c = t.shape
                qkv = attn.qkv(blk.norm1(t)).reshape(b, n, 3, h, c // h).permute(2, 0, 3, 1, 4)
                q, k = qkv[0], qkv[1]
                out[f"keys{i}"] = k.transpose(1, 2).reshape(b, n, c)
                if i == self.a:
                    out[f"attn{i}"] = ((q * attn.scale) @ k.transpose(-2, -1)).softmax(dim=-1)
            t = blk(t)
        out["tokens"] = self.vit.norm(t)
        return tuple(out[k] for k in self.names())

    def names(self):
        return [f"keys{self.m}", f"keys{self.a}", f"attn{self.a}", "tokens"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hub", required=True, help="torch.hub repo (e.g. facebookresearch/dinov2) or a local clone")
    ap.add_argument("--source", default="github", choices=["github", "local"])
    ap.add_argument("--name", required=True, help="hub entry point, e.g. dinov2_vits14, dinov2_vitb14_reg, dino_vits8")
    ap.add_argument("--match-layer", type=int, default=9)
    ap.add_argument("--align-layer", type=int, default=11)
    ap.add_argument("--size", type=int, default=448, help="trace size (any multiple of the patch size works after)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    vit = torch.hub.load(a.hub, a.name, source=a.source).eval()
    patch = vit.patch_embed.patch_size
    patch = patch[0] if isinstance(patch, (tuple, list)) else patch
    registers = getattr(vit, "num_register_tokens", 0)
    heads = vit.blocks[a.align_layer].attn.num_heads
    model = Features(vit, a.match_layer, a.align_layer)
    x = torch.zeros(1, 3, a.size, a.size)
    names = model.names()
    dyn = {"input_image": {0: "batch", 2: "height", 3: "width"}}
    dyn.update({n: {0: "batch", 1: "tokens"} for n in names if not n.startswith("attn")})
    dyn[names[2]] = {0: "batch", 2: "tokens", 3: "tokens"}
    torch.onnx.export(model, x, a.out, input_names=["input_image"], output_names=names, dynamic_axes=dyn, opset_version=17)
    spec = {
        "input": "input_image",
        "layout": "NCHW",
        "patch_size": patch,
        "mean": [0.485, 0.456, 0.406],
        "std": [0.229, 0.224, 0.225],
        "prefix_tokens": 1 + registers,
        "matching_output": names[0],
        "alignment_output": names[1],
        "attention_output": names[2],
        "saliency_heads": list(range(heads)),
        "fixed_size": None,
    }
    pathlib.Path(a.out).with_suffix(".json").write_text(json.dumps(spec, indent=2) + "\n")
    print(f"wrote {a.out} and {pathlib.Path(a.out).with_suffix('.json')}")


if __name__ == "__main__":
    main()
