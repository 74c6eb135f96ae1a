// The replay page's renderer and controls (inlined by harness/src/report/replay.rs): a small
// canvas-2D renderer of its own (shapes tessellated here, flat-shaded, drawn far to near), so
// that the page needs no library, no server and no network. The data it draws were computed
// by the harness; nothing here simulates.
"use strict";
(function () {
  const errors = [];
  let views = [];
  const statusEl = document.getElementById("status");
  window.addEventListener("error", (e) => { errors.push(String(e.message)); publish(); });
  const consoleError = console.error.bind(console);
  console.error = (...a) => { errors.push(a.map(String).join(" ")); consoleError(...a); };

  const D = JSON.parse(document.getElementById("replay-data").textContent);
  const W = 560, H = 420, BG = [250, 250, 248];

  // ---- vectors and poses (a pose is [x, y, z, qx, qy, qz, qw]) ----
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm = (a) => { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; };
  function rotate(p, v) {
    const q = [p[3], p[4], p[5]], w = p[6];
    const t = mul(cross(q, v), 2);
    return add(add(v, mul(t, w)), cross(q, t));
  }
  const place = (p, v) => add(rotate(p, v), [p[0], p[1], p[2]]);

  // ---- tessellation of the collider shapes, in their own frames ----
  function sphereTris(c, r, n) {
    const out = [];
    const at = (i, j) => {
      const th = Math.PI * i / n, ph = 2 * Math.PI * j / (2 * n);
      return [c[0] + r * Math.sin(th) * Math.cos(ph), c[1] + r * Math.sin(th) * Math.sin(ph), c[2] + r * Math.cos(th)];
    };
    for (let i = 0; i < n; i++) for (let j = 0; j < 2 * n; j++) {
      const a = at(i, j), b = at(i + 1, j), c2 = at(i + 1, j + 1), d = at(i, j + 1);
      if (i > 0) out.push([a, b, d]);
      if (i < n - 1) out.push([b, c2, d]);
    }
    return out;
  }
  // A tube of radius r from a to b (with caps when `caps`).
  function tubeTris(a, b, r, n, caps) {
    const ax = norm(sub(b, a));
    const helper = Math.abs(ax[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0];
    const u = norm(cross(ax, helper)), v = cross(ax, u);
    const ring = (c) => Array.from({ length: n }, (_, k) => {
      const t = 2 * Math.PI * k / n;
      return add(c, add(mul(u, r * Math.cos(t)), mul(v, r * Math.sin(t))));
    });
    const ra = ring(a), rb = ring(b), out = [];
    for (let k = 0; k < n; k++) {
      const k2 = (k + 1) % n;
      out.push([ra[k], rb[k], rb[k2]], [ra[k], rb[k2], ra[k2]]);
      if (caps) out.push([a, ra[k2], ra[k]], [b, rb[k], rb[k2]]);
    }
    return out;
  }
  function shapeTris(s) {
    switch (s.kind) {
      case "ball": return sphereTris([0, 0, 0], s.radius_m, 7);
      case "cuboid": {
        const [x, y, z] = s.half_m, out = [];
        const c = (i) => [(i & 1 ? x : -x), (i & 2 ? y : -y), (i & 4 ? z : -z)];
        for (const f of [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]) {
          out.push([c(f[0]), c(f[1]), c(f[2])], [c(f[0]), c(f[2]), c(f[3])]);
        }
        return out;
      }
      case "capsule":
        return tubeTris(s.a_m, s.b_m, s.radius_m, 14, false)
          .concat(sphereTris(s.a_m, s.radius_m, 6), sphereTris(s.b_m, s.radius_m, 6));
      case "cylinder":
        return tubeTris([0, -s.half_height_m, 0], [0, s.half_height_m, 0], s.radius_m, 18, true);
      case "hull":
      case "mesh":
        return s.triangles.map((t) => t.map((i) => s.points_m[i]));
      default:
        throw new Error("replay: unknown shape kind " + s.kind);
    }
  }
  const armTris = D.arm_shapes.map(shapeTris);
  const obstTris = D.obstacle_shapes.map((parts) => parts.map(shapeTris));

  // ---- the camera, shared by every view: it frames the paths, the arm and the obstacles ----
  const allPts = [D.start_m, D.goal_m, [0, 0, 0]];
  for (const v of D.views) {
    for (const p of v.tcp_m) allPts.push(p);
    if (v.arm.length) for (const pose of v.arm[0]) allPts.push(pose.slice(0, 3));
    const last = v.obstacles.length ? v.obstacles[v.obstacles.length - 1] : [];
    last.forEach(([, parts], o) => parts.forEach((pose, k) => {
      for (const t of obstTris[o][k]) for (const c of t) allPts.push(place(pose, c));
    }));
  }
  const lo = [0, 1, 2].map((k) => Math.min(...allPts.map((p) => p[k])));
  const hi = [0, 1, 2].map((k) => Math.max(...allPts.map((p) => p[k])));
  const cam = {
    target: mul(add(lo, hi), 0.5),
    az: -1.35, el: 0.38,
    dist: 1.25 * Math.max(0.5, Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2])),
  };
  const LIGHT = norm([0.4, -0.3, 0.85]);
  function basis() {
    const eye = add(cam.target, mul([Math.cos(cam.el) * Math.cos(cam.az), Math.cos(cam.el) * Math.sin(cam.az), Math.sin(cam.el)], cam.dist));
    const fwd = norm(sub(cam.target, eye));
    const right = norm(cross(fwd, [0, 0, 1]));
    return { eye, fwd, right, up: cross(right, fwd), f: 1.2 * H };
  }
  function project(B, p) {
    const d = sub(p, B.eye), z = dot(d, B.fwd);
    if (z < 0.05) return null;
    return [W / 2 + B.f * dot(d, B.right) / z, H / 2 - B.f * dot(d, B.up) / z, z];
  }

  // ---- drawing one view at one step ----
  const rgb = (c, k, a) => `rgba(${Math.round(c[0] * k)},${Math.round(c[1] * k)},${Math.round(c[2] * k)},${a})`;
  // The figures' colours: Agent#1 the paper's purple, Agent#2 its cyan.
  const AGENT = { 0: "#333", 1: "rgb(140,40,170)", 2: "rgb(0,175,200)" };
  function draw(view, ctx, i) {
    const B = project.bind(null, basis());
    const items = [];
    const tri = (pts, color, alpha) => {
      const p = pts.map(B);
      if (p.some((x) => x === null)) return;
      const n = norm(cross(sub(pts[1], pts[0]), sub(pts[2], pts[0])));
      const k = 0.45 + 0.55 * Math.abs(dot(n, LIGHT));
      items.push({ z: (p[0][2] + p[1][2] + p[2][2]) / 3, tri: p, fill: rgb(color, k, alpha) });
    };
    const seg = (a, b, stroke, width) => {
      const pa = B(a), pb = B(b);
      if (pa && pb) items.push({ z: (pa[2] + pb[2]) / 2 - 1e-3, seg: [pa, pb], stroke, width });
    };
    const dotAt = (p, color, r) => { const q = B(p); if (q) items.push({ z: q[2] - 2e-3, dot: q, fill: color, r }); };

    for (let g = -10; g <= 15; g++) {
      seg([g / 10, -1, 0], [g / 10, 1, 0], "#e2e2de", 1);
      if (g <= 10) seg([-1, g / 10, 0], [1.5, g / 10, 0], "#e2e2de", 1);
    }
    const touching = new Set(view.touching[i]);
    view.arm[i].forEach((pose, k) => {
      const color = touching.has(k) ? [220, 30, 30] : [140, 160, 190];
      for (const t of armTris[k]) tri(t.map((v) => place(pose, v)), color, 1);
    });
    view.obstacles[i].forEach(([present, parts], o) => {
      parts.forEach((pose, k) => {
        for (const t of obstTris[o][k]) tri(t.map((v) => place(pose, v)), [200, 130, 60], present ? 0.9 : 0.12);
      });
    });
    // A ray without a target is drawn 0.3 m long, so that the head's layout stays readable.
    for (const [o, end, valid] of view.rays[i]) {
      const tip = valid ? end : add(o, mul(norm(sub(end, o)), Math.min(0.3, Math.hypot(...sub(end, o)))));
      seg(o, tip, valid ? "rgba(0,150,70,0.9)" : "rgba(120,120,120,0.3)", 1);
      if (valid) dotAt(end, "#0a8f3c", 3);
    }
    for (let k = 1; k < view.tcp_m.length; k++) {
      const done = k <= i;
      seg(view.tcp_m[k - 1], view.tcp_m[k], done ? AGENT[view.acting[k]] || "#333" : "rgba(0,0,0,0.18)", done ? 2.5 : 1);
    }
    dotAt(D.start_m, "#2a9d3a", 6);
    dotAt(D.goal_m, "#d4a000", 7);
    dotAt(view.tcp_m[i], "#000", 4);
    const n = view.nearest;
    if (n) {
      const on = n.step === i;
      seg(n.arm_m, n.obstacle_m, on ? "#ff7f00" : "rgba(255,127,0,0.45)", on ? 3 : 1.5);
      dotAt(n.obstacle_m, on ? "#ff7f00" : "rgba(255,127,0,0.6)", on ? 5 : 3);
    }
    items.sort((a, b) => b.z - a.z);
    ctx.fillStyle = rgb(BG, 1, 1);
    ctx.fillRect(0, 0, W, H);
    ctx.lineJoin = "round";
    for (const it of items) {
      if (it.tri) {
        ctx.beginPath();
        ctx.moveTo(it.tri[0][0], it.tri[0][1]);
        ctx.lineTo(it.tri[1][0], it.tri[1][1]);
        ctx.lineTo(it.tri[2][0], it.tri[2][1]);
        ctx.closePath();
        ctx.fillStyle = it.fill;
        ctx.strokeStyle = it.fill;
        ctx.lineWidth = 0.6;
        ctx.fill();
        ctx.stroke();
      } else if (it.seg) {
        ctx.beginPath();
        ctx.moveTo(it.seg[0][0], it.seg[0][1]);
        ctx.lineTo(it.seg[1][0], it.seg[1][1]);
        ctx.strokeStyle = it.stroke;
        ctx.lineWidth = it.width;
        ctx.stroke();
      } else {
        ctx.beginPath();
        ctx.arc(it.dot[0], it.dot[1], it.r, 0, 2 * Math.PI);
        ctx.fillStyle = it.fill;
        ctx.fill();
      }
    }
  }

  // ---- the page: one panel per controller, one slider for all ----
  const mm = (m) => (m * 1000).toFixed(1).padStart(7) + " mm";
  views = D.views.map((v) => {
    const el = document.createElement("section");
    el.className = "view";
    const h = document.createElement("h2");
    h.textContent = `${v.controller} (${v.variant}): final e ${(v.e_final_m * 1000).toFixed(2)} mm` + (v.collision ? ", contact" : "");
    const canvas = document.createElement("canvas");
    canvas.width = W; canvas.height = H;
    const info = document.createElement("div");
    info.className = "info";
    el.append(h, canvas, info);
    document.getElementById("views").append(el);
    const box = document.createElement("label");
    const cb = document.createElement("input");
    cb.type = "checkbox"; cb.checked = true;
    cb.addEventListener("change", () => { el.style.display = cb.checked ? "" : "none"; });
    box.append(cb, " " + v.controller);
    document.getElementById("toggles").append(box);
    return { v, el, ctx: canvas.getContext("2d"), info, canvas };
  });
  const slider = document.getElementById("step");
  const longest = Math.max(1, ...D.views.map((v) => v.t.length));
  slider.max = String(longest - 1);
  let step = 0;

  function render() {
    document.getElementById("stepno").textContent = `step ${step + 1} / ${longest}`;
    for (const w of views) {
      const v = w.v;
      if (!v.t.length) { w.info.textContent = "no steps"; continue; }
      const i = Math.min(step, v.t.length - 1);
      draw(v, w.ctx, i);
      const who = v.acting[i] ? `Agent#${v.acting[i]}` : "—";
      w.info.innerHTML = "";
      const line = `t ${String(v.t[i]).padStart(3)}  e ${mm(v.e_m[i])}  d_obs ${mm(v.d_obs_m[i])} (truth ${mm(v.d_obs_truth_m[i])})\n` +
        `clearance ${mm(v.clearance_m[i])}  acting ${who}` + (v.nearest && v.nearest.step === i ? "  ← nearest approach" : "");
      w.info.append(line);
      if (v.contact[i]) {
        const c = document.createElement("span");
        c.className = "contact";
        c.textContent = "  CONTACT: " + v.touching[i].map((k) => D.arm_links[k]).join(", ");
        w.info.append(c);
      }
    }
    slider.value = String(step);
    publish();
  }

  // What a test reads without a debugger: errors, the step, and a digest of every canvas.
  function publish() {
    const digests = views.map((w) => {
      const px = w.ctx.getImageData(0, 0, W, H).data;
      let h = 2166136261, inked = 0;
      for (let k = 0; k < px.length; k += 4) {
        if (px[k] !== BG[0] || px[k + 1] !== BG[1] || px[k + 2] !== BG[2]) inked++;
        h = Math.imul(h ^ (px[k] * 65536 + px[k + 1] * 256 + px[k + 2]), 16777619) >>> 0;
      }
      return { hash: h.toString(16), inked: inked / (W * H) };
    });
    statusEl.textContent = JSON.stringify({ errors, step, views: digests });
    document.body.dataset.status = errors.length ? "error" : "ok";
  }

  slider.addEventListener("input", () => { step = Number(slider.value); render(); });
  let timer = null;
  const playBtn = document.getElementById("play");
  function toggle() {
    if (timer) { clearInterval(timer); timer = null; playBtn.textContent = "play"; return; }
    if (step >= longest - 1) step = 0;
    playBtn.textContent = "pause";
    timer = setInterval(() => { if (step >= longest - 1) toggle(); else { step++; render(); } }, 80);
  }
  playBtn.addEventListener("click", toggle);
  document.getElementById("nearest").addEventListener("click", () => {
    const n = D.views.find((v) => v.nearest);
    if (n) { step = n.nearest.step; render(); }
  });
  document.addEventListener("keydown", (e) => {
    if (e.key === "ArrowRight") { step = Math.min(longest - 1, step + 1); render(); }
    else if (e.key === "ArrowLeft") { step = Math.max(0, step - 1); render(); }
    else if (e.key === " ") { e.preventDefault(); toggle(); }
  });
  for (const w of views) {
    let drag = null;
    w.canvas.addEventListener("contextmenu", (e) => e.preventDefault());
    w.canvas.addEventListener("mousedown", (e) => { drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 }; });
    window.addEventListener("mouseup", () => { drag = null; });
    window.addEventListener("mousemove", (e) => {
      if (!drag) return;
      const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      drag.x = e.clientX; drag.y = e.clientY;
      if (drag.pan) {
        const B = basis(), s = cam.dist / B.f;
        cam.target = add(cam.target, add(mul(B.right, -dx * s), mul(B.up, dy * s)));
      } else {
        cam.az -= dx * 0.01;
        cam.el = Math.max(-1.4, Math.min(1.4, cam.el + dy * 0.01));
      }
      render();
    });
    w.canvas.addEventListener("wheel", (e) => {
      e.preventDefault();
      cam.dist *= Math.pow(1.1, Math.sign(e.deltaY));
      render();
    }, { passive: false });
  }

  // `#step=N&az=A&el=E`: where the page opens (1-based step; angles in radians).
  const hash = new URLSearchParams(location.hash.slice(1));
  if (hash.has("step")) step = Math.max(0, Math.min(longest - 1, Number(hash.get("step")) - 1));
  if (hash.has("az")) cam.az = Number(hash.get("az"));
  if (hash.has("el")) cam.el = Number(hash.get("el"));
  render();
})();
