// A small viewer for the fitted body's .glb (binary glTF 2.0: POSITION and triangle
// indices), drawn on a 2D canvas: flat-shaded, far triangles first.
// Drag to turn about the vertical, shift-drag (or a vertical drag) to tilt.
"use strict";

window.bodyshapeViewer = (() => {
  // The mesh in a .glb: {positions: Float32Array [3V], indices: Uint32Array [3T]}.
  function readGlb(buffer) {
    const view = new DataView(buffer);
    if (view.getUint32(0, true) !== 0x46546c67) throw new Error("not a .glb file");
    let offset = 12;
    let json = null;
    let bin = null;
    while (offset + 8 <= buffer.byteLength) {
      const length = view.getUint32(offset, true);
      const type = view.getUint32(offset + 4, true);
      const start = offset + 8;
      if (type === 0x4e4f534a) json = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, start, length)));
      if (type === 0x004e4942) bin = start;
      offset = start + length;
    }
    if (!json || bin === null) throw new Error("the .glb has no JSON or binary chunk");
    const primitive = json.meshes[0].primitives[0];
    const accessor = (k) => {
      const a = json.accessors[k];
      const bv = json.bufferViews[a.bufferView];
      const at = bin + (bv.byteOffset || 0) + (a.byteOffset || 0);
      const size = { SCALAR: 1, VEC3: 3 }[a.type];
      const n = a.count * size;
      if (a.componentType === 5126) return new Float32Array(buffer.slice(at, at + 4 * n));
      if (a.componentType === 5125) return new Uint32Array(buffer.slice(at, at + 4 * n));
      if (a.componentType === 5123) return Uint32Array.from(new Uint16Array(buffer.slice(at, at + 2 * n)));
      throw new Error("unsupported accessor type " + a.componentType);
    };
    return { positions: accessor(primitive.attributes.POSITION), indices: accessor(primitive.indices) };
  }

  function draw(canvas, mesh, yaw, pitch) {
    const ctx = canvas.getContext("2d");
    const { positions: p, indices } = mesh;
    const n = p.length / 3;
    let lo = [Infinity, Infinity, Infinity];
    let hi = [-Infinity, -Infinity, -Infinity];
    for (let i = 0; i < n; i++) for (let c = 0; c < 3; c++) {
      lo[c] = Math.min(lo[c], p[3 * i + c]);
      hi[c] = Math.max(hi[c], p[3 * i + c]);
    }
    const centre = [0, 1, 2].map((c) => (lo[c] + hi[c]) / 2);
    const span = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) || 1;
    const scale = 0.9 * Math.min(canvas.width, canvas.height) / span;
    const [cy, sy, cp, sp] = [Math.cos(yaw), Math.sin(yaw), Math.cos(pitch), Math.sin(pitch)];
    const q = new Float32Array(3 * n);
    for (let i = 0; i < n; i++) {
      const x = p[3 * i] - centre[0], y = p[3 * i + 1] - centre[1], z = p[3 * i + 2] - centre[2];
      const x1 = cy * x + sy * z, z1 = -sy * x + cy * z;
      const y2 = cp * y - sp * z1, z2 = sp * y + cp * z1;
      q[3 * i] = canvas.width / 2 + scale * x1;
      q[3 * i + 1] = canvas.height / 2 - scale * y2;
      q[3 * i + 2] = scale * z2;
    }
    const faces = [];
    const light = [-0.3, 0.5, 0.81];
    for (let t = 0; t < indices.length; t += 3) {
      const a = 3 * indices[t], b = 3 * indices[t + 1], c = 3 * indices[t + 2];
      const ux = q[b] - q[a], uy = q[b + 1] - q[a + 1], uz = q[b + 2] - q[a + 2];
      const vx = q[c] - q[a], vy = q[c + 1] - q[a + 1], vz = q[c + 2] - q[a + 2];
      // Painter's order draws the nearest faces last, so no face needs culling; the
      // shade reads the face's normal against a light from the viewer's upper left.
      const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      const len = Math.hypot(nx, ny, nz) || 1;
      const shade = Math.abs(nx * light[0] - ny * light[1] + nz * light[2]) / len;
      faces.push([q[a + 2] + q[b + 2] + q[c + 2], a, b, c, shade]);
    }
    faces.sort((f, g) => f[0] - g[0]);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    for (const [, a, b, c, shade] of faces) {
      const v = Math.round(60 + 170 * shade);
      ctx.fillStyle = ctx.strokeStyle = `rgb(${v},${Math.round(v * 0.93)},${Math.round(v * 0.85)})`;
      ctx.beginPath();
      ctx.moveTo(q[a], q[a + 1]);
      ctx.lineTo(q[b], q[b + 1]);
      ctx.lineTo(q[c], q[c + 1]);
      ctx.closePath();
      ctx.fill();
      ctx.stroke();
    }
  }

  // Shows the .glb in `buffer` on `canvas`, turned by dragging.
  function show(canvas, buffer) {
    const mesh = readGlb(buffer);
    let yaw = 0, pitch = 0, from = null, pending = false;
    const redraw = () => {
      if (pending) return;
      pending = true;
      requestAnimationFrame(() => { pending = false; draw(canvas, mesh, yaw, pitch); });
    };
    canvas.onpointerdown = (e) => { from = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); };
    canvas.onpointerup = () => { from = null; };
    canvas.onpointermove = (e) => {
      if (!from) return;
      yaw += (e.clientX - from[0]) * 0.01;
      pitch = Math.max(-1.2, Math.min(1.2, pitch + (e.clientY - from[1]) * 0.01));
      from = [e.clientX, e.clientY];
      redraw();
    };
    draw(canvas, mesh, yaw, pitch);
    canvas.dataset.triangles = String(mesh.indices.length / 3);
  }

  return { show, readGlb };
})();
