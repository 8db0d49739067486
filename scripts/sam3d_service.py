#!/usr/bin/env python3
"""HTTP service that puts SAM 3D Objects behind ras's `sam3d-http` asset backend.

Run it beside your SAM 3D Objects installation (its weights never leave your machine):

    SAM3D_OBJECTS_DIR=/path/to/sam-3d-objects \
        python3 scripts/sam3d_service.py --port 8765 --adapter sam3d_objects_adapter:generate

and point ras at it in a config:

    backends:
      asset: { backend: sam3d-http, url: "http://127.0.0.1:8765", timeout_s: 600 }

Contract (see crates/ras-backends/src/asset_http.rs):
  POST /v1/generate  {"image_png_b64", "mask_png_b64", "pointmap"?: {"width","height","data_b64"}}
  -> 200 {"glb_b64", "layout": {"rotation_xyzw", "translation", "scale"}}
  GET /v1/health -> 200 {"ok": true, "adapter": "module:function" | "fake"}  (`ras models check`)
  The point map (float32 x,y,z per pixel) and the returned layout use the OpenCV camera frame of
  the view (x right, y down, z forward). SAM 3D works in PyTorch3D's camera frame (x left, y up,
  z forward): an adapter converts with p_py3d = diag(-1, -1, 1) p_opencv, and converts the
  layout back the same way.

The adapter is `module:function`, called as
    function(image_rgb: numpy uint8 HxWx3, mask: numpy bool HxW, pointmap: numpy float32 HxWx3 | None)
      -> (glb_bytes, rotation_xyzw, translation_xyz, scale)
so the lines that call a SAM 3D Objects version live in the adapter, not here.
`scripts/sam3d_objects_adapter.py` is the one for SAM 3D Objects' public `notebook/inference.py`
API (frame conversions documented and tested there); write another for a different release.

`--fake` answers every request with a cube placed on the masked point map (no model needed):
it exists to test the protocol end to end.
"""

import argparse
import base64
import importlib
import io
import json
import os
import struct
import sys
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


def cube_glb():
    """A unit cube (canonical frame: y up, origin at the bottom centre) as a minimal GLB."""
    pos = [(x, y, z) for x in (-0.5, 0.5) for y in (0.0, 1.0) for z in (-0.5, 0.5)]
    tris = [(0, 1, 2), (1, 3, 2), (4, 6, 5), (5, 6, 7), (0, 4, 1), (1, 4, 5),
            (2, 3, 6), (3, 7, 6), (0, 2, 4), (2, 6, 4), (1, 5, 3), (3, 5, 7)]
    vbytes = b"".join(struct.pack("<3f", *p) for p in pos)
    ibytes = b"".join(struct.pack("<3I", *t) for t in tris)
    buf = vbytes + ibytes
    gltf = {
        "asset": {"version": "2.0", "generator": "sam3d_service.py --fake"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "cube", "mesh": 0}],
        "meshes": [{"name": "cube", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": len(buf)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(vbytes), "target": 34962},
            {"buffer": 0, "byteOffset": len(vbytes), "byteLength": len(ibytes), "target": 34963},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3",
             "min": [-0.5, 0.0, -0.5], "max": [0.5, 1.0, 0.5]},
            {"bufferView": 1, "componentType": 5125, "count": len(tris) * 3, "type": "SCALAR"},
        ],
    }
    js = json.dumps(gltf).encode()
    js += b" " * ((4 - len(js) % 4) % 4)
    buf += b"\0" * ((4 - len(buf) % 4) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(buf), 0x004E4942) + buf
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def png_size_and_pixels(data):
    """Decodes an 8-bit PNG with the standard library (no Pillow needed for --fake)."""
    import zlib
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, w, h, ctype = 8, b"", 0, 0, 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        chunk = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", chunk[:10])
            assert depth == 8, "only 8-bit PNGs"
        elif kind == b"IDAT":
            idat += chunk
        pos += 12 + n
    ch = {0: 1, 2: 3, 4: 2, 6: 4}[ctype]
    raw = zlib.decompress(idat)
    stride = w * ch
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - ch] if i >= ch else 0
            b = prev[i]
            c = prev[i - ch] if i >= ch else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line))
        prev = line
    return w, h, ch, rows


def png_size(data):
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    return struct.unpack(">II", data[16:24])


def fake_generate(req):
    w, h, ch, rows = png_size_and_pixels(base64.b64decode(req["mask_png_b64"]))
    iw, ih = png_size(base64.b64decode(req["image_png_b64"]))
    if (iw, ih) != (w, h):
        raise ValueError(f"mask is {w}x{h} but the image is {iw}x{ih}")
    pts = []
    pm = req.get("pointmap")
    if pm:
        raw = base64.b64decode(pm["data_b64"])
        for y in range(h):
            for x in range(w):
                if rows[y][x * ch] > 127:
                    px, py, pz = struct.unpack_from("<3f", raw, (y * w + x) * 12)
                    if pz > 0:
                        pts.append((px, py, pz))
    if pts:
        n = len(pts)
        centre = [sum(p[k] for p in pts) / n for k in range(3)]
        extent = max(max(p[k] for p in pts) - min(p[k] for p in pts) for k in range(3))
        scale = max(extent, 1e-6)
        # Cube origin is its bottom centre; "down" in the OpenCV camera is +y.
        translation = [centre[0], centre[1] + scale / 2, centre[2]]
    else:
        translation, scale = [0.0, 0.0, 2.0], 1.0
    # Canonical y up -> camera up (-y): a rotation of pi about x.
    return cube_glb(), [1.0, 0.0, 0.0, 0.0], translation, scale


def adapter_generate(fn):
    def run(req):
        import numpy as np
        from PIL import Image
        img = np.asarray(Image.open(io.BytesIO(base64.b64decode(req["image_png_b64"]))).convert("RGB"))
        mask = np.asarray(Image.open(io.BytesIO(base64.b64decode(req["mask_png_b64"]))).convert("L")) > 127
        pm = req.get("pointmap")
        points = None
        if pm:
            points = np.frombuffer(base64.b64decode(pm["data_b64"]), dtype="<f4").reshape(pm["height"], pm["width"], 3)
        return fn(img, mask, points)
    return run


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=8765, help="0 picks a free port (printed on stdout)")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--adapter", help="module:function calling SAM 3D Objects (see above)")
    g.add_argument("--fake", action="store_true", help="answer with a cube (protocol tests)")
    args = ap.parse_args()
    adapter_name = "fake" if args.fake else args.adapter
    if args.fake:
        generate = fake_generate
    else:
        mod, _, fn = args.adapter.partition(":")
        # Adapters shipped beside this script (sam3d_objects_adapter) import without PYTHONPATH.
        sys.path.insert(1, os.path.dirname(os.path.abspath(__file__)))
        generate = adapter_generate(getattr(importlib.import_module(mod), fn or "generate"))

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *a):
            pass

        def reply(self, code, obj):
            body = json.dumps(obj).encode()
            self.send_response(code)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self):
            if self.path.rstrip("/") != "/v1/health":
                return self.reply(404, {"error": f"unknown path {self.path}"})
            self.reply(200, {"ok": True, "adapter": adapter_name})

        def do_POST(self):
            if self.path.rstrip("/") != "/v1/generate":
                return self.reply(404, {"error": f"unknown path {self.path}"})
            try:
                req = json.loads(self.rfile.read(int(self.headers.get("Content-Length", 0))))
                glb, rot, trans, scale = generate(req)
            except Exception as e:  # report, never crash the service
                return self.reply(400, {"error": f"{type(e).__name__}: {e}"})
            self.reply(200, {"glb_b64": base64.b64encode(glb).decode(),
                             "layout": {"rotation_xyzw": list(rot), "translation": list(trans), "scale": scale}})

    server = ThreadingHTTPServer((args.host, args.port), Handler)
    print(f"listening on {server.server_address[1]}", flush=True)
    server.serve_forever()


if __name__ == "__main__":
    sys.exit(main())
