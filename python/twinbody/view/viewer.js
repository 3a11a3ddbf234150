/* twinbody's mechanism viewer: draws a scene (and animates Results) on a canvas.
 * Written for twinbody, no library: the page that holds it needs no network. The data comes from
 * twinbody.view.page (Python): bodies' vertices in their frames, joints, springs and drives that
 * refer to them, and per result the frame times and the poses (base64 float32). Planar scenes are
 * drawn as spatial ones with z = 0, seen from +z with the orbit turned off. */
(function () {
  "use strict";
  if (window.TwinbodyView) return;

  // ---- small vector helpers (3 components) --------------------------------------------------
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const norm = (a) => Math.sqrt(dot(a, a));
  const unit = (a) => { const n = norm(a); return n > 0 ? mul(a, 1 / n) : [0, 0, 0]; };
  const three = (p) => [p[0], p[1], p.length > 2 ? p[2] : 0];

  function decode(b64, Type) {
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }
  function niceStep(x) {  // the largest 1, 2 or 5 x 10^k not above x
    const e = Math.floor(Math.log10(x)), b = Math.pow(10, e);
    for (const m of [5, 2, 1]) if (m * b <= x * (1 + 1e-12)) return m * b;
    return b;
  }
  function fmtLength(m) {
    if (m >= 1) return +m.toPrecision(3) + " m";
    if (m >= 0.01) return +(m * 100).toPrecision(3) + " cm";
    return +(m * 1000).toPrecision(3) + " mm";
  }
  function rgba(hex, a) {
    const h = hex.replace("#", "");
    const n = parseInt(h.length === 3 ? h.split("").map((c) => c + c).join("") : h, 16);
    return `rgba(${(n >> 16) & 255},${(n >> 8) & 255},${n & 255},${a})`;
  }
  function quatMatrix(q, o) {  // body to world, row-major, from the unit quaternion at q[o..o+3]
    const e0 = q[o], e1 = q[o + 1], e2 = q[o + 2], e3 = q[o + 3];
    return [1 - 2 * (e2 * e2 + e3 * e3), 2 * (e1 * e2 - e0 * e3), 2 * (e1 * e3 + e0 * e2),
      2 * (e1 * e2 + e0 * e3), 1 - 2 * (e1 * e1 + e3 * e3), 2 * (e2 * e3 - e0 * e1),
      2 * (e1 * e3 - e0 * e2), 2 * (e2 * e3 + e0 * e1), 1 - 2 * (e1 * e1 + e2 * e2)];
  }

  // ---- camera: orthographic or perspective, orbiting a target ------------------------------
  // Same default as twinbody.view.still.Camera: up is against gravity (z without gravity).
  class Camera {
    constructor(data) {
      this.dim = data.dim;
      const lo = three(data.bounds[0]), hi = three(data.bounds[1]);
      this.centre = mul(add(lo, hi), 0.5);
      this.size = Math.max(norm(sub(hi, lo)), 1e-9);
      this.extent = sub(hi, lo);
      this.up = data.camera.up;
      this.e1 = data.camera.e1;
      this.e2 = cross(this.up, this.e1);
      this.az0 = data.camera.azimuth;
      this.el0 = data.camera.elevation;
      this.perspective = false;
      this.reset();
    }
    reset() {
      this.az = this.az0; this.el = this.el0; this.zoom = 1; this.pan = [0, 0]; this.target = this.centre.slice();
    }
    frame(W, H) {  // the basis and scale for a canvas of W x H css pixels
      this.W = W; this.H = H;
      if (this.dim === 2) {
        this.d = [0, 0, 1]; this.r = [1, 0, 0]; this.u = [0, 1, 0];
        const w = Math.max(this.extent[0], 1e-9 * this.size), h = Math.max(this.extent[1], 1e-9 * this.size);
        this.fit = 0.9 * Math.min(W / w, H / h);
      } else {
        if (this.fitFor !== W + "x" + H) {  // fit the box's corners as the default camera sees them
          this.orient(this.az0, this.el0);
          let wx = 0, wy = 0;
          for (let k = 0; k < 8; k++) {
            const p = sub([k & 1 ? this.extent[0] : 0, k & 2 ? this.extent[1] : 0, k & 4 ? this.extent[2] : 0], mul(this.extent, 0.5));
            wx = Math.max(wx, Math.abs(dot(p, this.r))); wy = Math.max(wy, Math.abs(dot(p, this.u)));
          }
          this.fit = 0.9 * Math.min(W / (2 * Math.max(wx, 1e-9 * this.size)), H / (2 * Math.max(wy, 1e-9 * this.size)));
          this.fitFor = W + "x" + H;
        }
        this.orient(this.az, this.el);
      }
      this.s = this.fit * this.zoom;
      this.dist = 2.5 * this.size;  // eye distance of the perspective camera
    }
    orient(az, el) {
      const c = Math.cos(el);
      this.d = add(add(mul(this.e1, c * Math.cos(az)), mul(this.e2, c * Math.sin(az))), mul(this.up, Math.sin(el)));
      this.r = unit(cross(mul(this.d, -1), this.up));
      this.u = cross(this.r, mul(this.d, -1));
    }
    project(p) {  // world -> [screen x, screen y, depth (larger: nearer), pixels per metre there]
      const q = sub(p, this.target);
      const x = dot(q, this.r), y = dot(q, this.u), z = dot(q, this.d);
      let s = this.s;
      if (this.perspective && this.dim === 3) s *= this.dist / Math.max(this.dist - z, 1e-3 * this.dist);
      return [this.W / 2 + this.pan[0] + s * x, this.H / 2 + this.pan[1] - s * y, z, s];
    }
  }

  // ---- the view -----------------------------------------------------------------------------
  class View {
    constructor(root, data) {
      this.t0 = performance.now();
      this.root = root;
      this.data = data;
      this.dim = data.dim;
      this.cam = new Camera(data);
      this.labels = data.labels;
      this.traces = new Set((data.traces || []).map((t) => t.join(":")));
      this.traceCache = new Map();
      this.results = data.results.map((r) => ({
        label: r.label, color: r.color, visible: r.visible, note: r.note,
        t: decode(r.t, Float64Array), poses: decode(r.poses, Float32Array),
        forces: r.forces ? decode(r.forces, Float32Array) : null,
      }));
      this.initial = Float64Array.from(data.initial);
      // each body's size (its vertices' span): symbols shrink when bodies are only a few pixels long
      this.sizes = data.bodies.map((b) => {
        let m = 0;
        for (const a of b.verts) for (const c of b.verts) m = Math.max(m, Math.hypot(a[0] - c[0], a[1] - c[1], (a[2] || 0) - (c[2] || 0)));
        return m;
      }).filter((m) => m > 0).sort((a, b) => a - b);
      this.nforces = data.drives.filter((d) => d.kind === "force").length;
      const lens = this.results.map((r) => r.t.length);
      this.master = this.results.length ? this.results[lens.indexOf(Math.max(...lens))].t : null;
      this.time = this.master ? this.master[0] : 0;
      this.playing = false;
      this.draws = 0;
      this.build();
      this.resize();
      this.loadMs = performance.now() - this.t0;
    }

    // ---- DOM --------------------------------------------------------------------------------
    build() {
      const d = this.data, el = (tag, cls, text) => {
        const e = document.createElement(tag);
        if (cls) e.className = cls;
        if (text !== undefined) e.textContent = text;
        return e;
      };
      this.root.classList.add("tbv");
      this.root.textContent = "";
      const wrap = el("div", "tbv-stage");
      this.canvas = el("canvas", "tbv-canvas");
      this.canvas.setAttribute("aria-label", `the mechanism ${d.name}`);
      this.tip = el("div", "tbv-tip");
      wrap.append(this.canvas, this.tip);
      const bar = el("div", "tbv-bar");
      if (this.master) {
        this.playBtn = el("button", "tbv-play", "\u25B6 play");
        this.playBtn.title = "play / pause (space)";
        this.prevBtn = el("button", "", "\u2190");
        this.prevBtn.title = "previous frame (left arrow)";
        this.nextBtn = el("button", "", "\u2192");
        this.nextBtn.title = "next frame (right arrow)";
        this.slider = el("input", "tbv-slider");
        Object.assign(this.slider, { type: "range", min: 0, max: this.master.length - 1, step: 1, value: 0 });
        this.slider.setAttribute("aria-label", "time");
        this.timeText = el("span", "tbv-time");
        this.speedSel = el("select", "tbv-speed");
        this.speedSel.title = "playback speed (simulated seconds per second)";
        const dur = this.master[this.master.length - 1] - this.master[0];
        const base = dur > 0 ? niceStep(dur / 10) : 1;
        const speeds = new Set([0.1, 0.2, 0.5, 1, 2, 5, 10].map((k) => +(base * k).toPrecision(3)));
        speeds.add(1);
        for (const s of [...speeds].sort((a, b) => a - b)) {
          const o = el("option", "", `${s}\u00D7`);
          o.value = s;
          if (s === +base.toPrecision(3)) o.selected = true;
          this.speedSel.append(o);
        }
        const sp = el("label", "", "speed ");
        sp.append(this.speedSel);
        bar.append(this.playBtn, this.prevBtn, this.nextBtn, this.slider, this.timeText, sp);
      }
      const opts = el("div", "tbv-bar");
      const check = (text, on, fn, title) => {
        const l = el("label", "tbv-check"), c = el("input");
        c.type = "checkbox"; c.checked = on;
        c.addEventListener("change", () => { fn(c.checked); this.draw(); });
        l.append(c, document.createTextNode(" " + text));
        if (title) l.title = title;
        opts.append(l);
        return c;
      };
      check("names", this.labels, (v) => { this.labels = v; }, "names of bodies, joints, springs and ground points");
      if (this.dim === 3) check("perspective", false, (v) => { this.cam.perspective = v; }, "perspective or orthographic camera");
      const reset = el("button", "", "reset view");
      reset.title = this.dim === 3 ? "drag: orbit, shift-drag: pan, wheel: zoom, double-click: reset" : "drag: pan, wheel: zoom, double-click: reset";
      reset.addEventListener("click", () => { this.cam.reset(); this.draw(); });
      opts.append(reset);
      this.results.forEach((r) => {
        const c = check(r.label, r.visible, (v) => { r.visible = v; });
        c.parentNode.style.color = r.color;
        c.parentNode.classList.add("tbv-result");
      });
      if (this.master) {
        const det = el("details", "tbv-traces"), sum = el("summary", "", "trace paths");
        det.append(sum);
        const box = el("div", "tbv-tracelist");
        d.bodies.forEach((b, bi) => b.points.forEach(([name, vi]) => {
          const key = `${bi}:${vi}`, l = el("label", "tbv-check"), c = el("input");
          c.type = "checkbox"; c.checked = this.traces.has(key);
          c.addEventListener("change", () => { if (c.checked) this.traces.add(key); else this.traces.delete(key); this.draw(); });
          l.append(c, document.createTextNode(` ${b.name}.${name}`));
          box.append(l);
        }));
        det.append(box);
        opts.append(det);
      }
      this.info = el("div", "tbv-info");
      this.info.textContent = this.results.map((r) => `${r.label}: ${r.note}`).join(" \u2022 ");
      this.root.append(wrap, bar, opts, this.info);
      this.ctx = this.canvas.getContext("2d");
      this.bind();
    }

    bind() {
      const cv = this.canvas;
      let drag = null;
      cv.tabIndex = 0;
      cv.addEventListener("pointerdown", (e) => {
        cv.focus({ preventScroll: true });
        drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button !== 0 || this.dim === 2 };
        cv.setPointerCapture(e.pointerId);
      });
      cv.addEventListener("pointermove", (e) => {
        if (drag) {
          const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
          drag.x = e.clientX; drag.y = e.clientY;
          if (drag.pan) { this.cam.pan[0] += dx; this.cam.pan[1] += dy; } else {
            this.cam.az -= dx * 0.01;
            this.cam.el = Math.max(-1.55, Math.min(1.55, this.cam.el + dy * 0.01));
          }
          this.draw();
        } else this.hover(e);
      });
      cv.addEventListener("pointerup", () => { drag = null; });
      cv.addEventListener("pointerleave", () => { this.tip.style.display = "none"; });
      cv.addEventListener("contextmenu", (e) => e.preventDefault());
      cv.addEventListener("dblclick", () => { this.cam.reset(); this.draw(); });
      cv.addEventListener("wheel", (e) => {
        e.preventDefault();
        const k = Math.exp(-e.deltaY * 0.0015), rect = cv.getBoundingClientRect();
        // zoom about the cursor: the point under it stays put
        const mx = e.clientX - rect.left - this.cam.W / 2, my = e.clientY - rect.top - this.cam.H / 2;
        this.cam.pan[0] = mx - (mx - this.cam.pan[0]) * k;
        this.cam.pan[1] = my - (my - this.cam.pan[1]) * k;
        this.cam.zoom *= k;
        this.draw();
      }, { passive: false });
      window.addEventListener("resize", () => this.resize());
      if (!this.master) return;
      this.playBtn.addEventListener("click", () => this.toggle());
      this.prevBtn.addEventListener("click", () => this.step(-1));
      this.nextBtn.addEventListener("click", () => this.step(1));
      this.slider.addEventListener("input", () => { this.pause(); this.time = this.master[+this.slider.value]; this.draw(); });
      this.root.tabIndex = 0;
      this.root.addEventListener("keydown", (e) => {
        // keys on the picture (or the view around it); a focused control keeps its own keys
        if (e.target !== this.root && e.target !== this.canvas) return;
        if (e.key === " ") { e.preventDefault(); this.toggle(); } else if (e.key === "ArrowRight") { e.preventDefault(); this.step(1); } else if (e.key === "ArrowLeft") { e.preventDefault(); this.step(-1); }
      });
    }

    resize() {
      const W = Math.max(200, this.root.clientWidth || 800);
      const H = Math.round(Math.min(640, Math.max(260, 0.6 * W)));
      const dpr = window.devicePixelRatio || 1;
      this.canvas.style.height = H + "px";
      this.canvas.width = Math.round(W * dpr);
      this.canvas.height = Math.round(H * dpr);
      this.dpr = dpr;
      this.draw();
    }

    // ---- time -------------------------------------------------------------------------------
    frameIndex(t) {  // the master frame at or before t
      const ts = this.master;
      let lo = 0, hi = ts.length - 1;
      if (t >= ts[hi]) return hi;
      while (hi - lo > 1) { const m = (lo + hi) >> 1; if (ts[m] <= t) lo = m; else hi = m; }
      return lo;
    }
    step(k) {
      this.pause();
      const i = Math.max(0, Math.min(this.master.length - 1, this.nearest(this.time) + k));
      this.time = this.master[i];
      this.draw();
    }
    nearest(t) {
      const i = this.frameIndex(t);
      return i + 1 < this.master.length && this.master[i + 1] - t < t - this.master[i] ? i + 1 : i;
    }
    toggle() { if (this.playing) this.pause(); else this.play(); }
    play() {
      const ts = this.master, end = ts[ts.length - 1];
      if (this.time >= end) this.time = ts[0];
      this.playing = true;
      this.playBtn.textContent = "\u275A\u275A pause";
      let last = performance.now();
      const tick = (now) => {
        if (!this.playing) return;
        this.time = Math.min(end, this.time + (now - last) / 1000 * +this.speedSel.value);
        last = now;
        this.draw();
        if (this.time >= end) this.pause(); else requestAnimationFrame(tick);
      };
      requestAnimationFrame(tick);
    }
    pause() {
      this.playing = false;
      if (this.playBtn) this.playBtn.textContent = "\u25B6 play";
    }

    // a result's pose at time t: linear between frames (quaternions normalised); i: the frame before
    poseAt(r, t) {
      const ts = r.t, n = ts.length, np = this.data.npose, P = r.poses;
      let lo = 0, hi = n - 1;
      if (t <= ts[0]) hi = 0; else if (t >= ts[n - 1]) lo = hi = n - 1;
      else while (hi - lo > 1) { const m = (lo + hi) >> 1; if (ts[m] <= t) lo = m; else hi = m; }
      const f = hi > lo ? (t - ts[lo]) / (ts[hi] - ts[lo]) : 0;
      const out = new Float64Array(np);
      for (let k = 0; k < np; k++) out[k] = P[lo * np + k] * (1 - f) + P[hi * np + k] * f;
      if (this.dim === 3 && f > 0) {
        this.data.bodies.forEach((b, bi) => {
          if (b.kind === "particle") return;
          const o = this.data.layout[bi][0] + 3;
          let s = 0;
          for (let k = 0; k < 4; k++) s += P[lo * np + o + k] * P[hi * np + o + k];
          const sg = s < 0 ? -1 : 1;
          let nn = 0;
          for (let k = 0; k < 4; k++) { out[o + k] = P[lo * np + o + k] * (1 - f) + sg * P[hi * np + o + k] * f; nn += out[o + k] * out[o + k]; }
          nn = Math.sqrt(nn);
          for (let k = 0; k < 4; k++) out[o + k] /= nn;
        });
      }
      return { pose: out, frame: lo, f };
    }

    // every body's rotation (row-major 3x3) and origin for a pose
    frames(pose) { return this.data.bodies.map((b, bi) => this.bodyFrame(pose, bi)); }
    bodyFrame(pose, bi) {
      const b = this.data.bodies[bi], o = this.data.layout[bi][0];
      if (b.kind === "particle") return { R: null, p: three([pose[o], pose[o + 1], this.dim === 3 ? pose[o + 2] : 0]) };
      if (this.dim === 2) {
        const c = Math.cos(pose[o + 2]), s = Math.sin(pose[o + 2]);
        return { R: [c, -s, 0, s, c, 0, 0, 0, 1], p: [pose[o], pose[o + 1], 0] };
      }
      return { R: quatMatrix(pose, o + 3), p: [pose[o], pose[o + 1], pose[o + 2]] };
    }
    static apply(F, v) {
      if (!F.R) return F.p.slice();
      const R = F.R, x = v[0], y = v[1], z = v.length > 2 ? v[2] : 0;
      return [F.p[0] + R[0] * x + R[1] * y + R[2] * z, F.p[1] + R[3] * x + R[4] * y + R[5] * z, F.p[2] + R[6] * x + R[7] * y + R[8] * z];
    }
    vertex(F, bi, vi) { return View.apply(F[bi], this.data.bodies[bi].verts[vi]); }
    where(F, a) { return a.body < 0 ? three(a.world) : this.vertex(F, a.body, a.vertex); }

    // the path of vertex (bi, vi) over a result's frames, world coordinates (cached)
    path(ri, key) {
      const ck = ri + "|" + key;
      if (this.traceCache.has(ck)) return this.traceCache.get(ck);
      const r = this.results[ri], [bi, vi] = key.split(":").map(Number), np = this.data.npose, n = r.t.length;
      const out = new Float64Array(3 * n), pose = new Float64Array(np), [o, m] = this.data.layout[bi];
      for (let i = 0; i < n; i++) {
        for (let k = o; k < o + m; k++) pose[k] = r.poses[i * np + k];
        const w = View.apply(this.bodyFrame(pose, bi), this.data.bodies[bi].verts[vi]);
        out[3 * i] = w[0]; out[3 * i + 1] = w[1]; out[3 * i + 2] = w[2];
      }
      this.traceCache.set(ck, out);
      return out;
    }

    // ---- drawing ----------------------------------------------------------------------------
    draw() {
      if (!this.ctx) return;
      const t0 = performance.now();
      const dpr = this.dpr, W = this.canvas.width / dpr, H = this.canvas.height / dpr, g = this.ctx;
      g.setTransform(dpr, 0, 0, dpr, 0, 0);
      g.fillStyle = "#ffffff";
      g.fillRect(0, 0, W, H);
      const cam = this.cam;
      cam.frame(W, H);
      const typical = this.sizes.length ? this.sizes[this.sizes.length >> 1] : 0.05 * cam.size;
      this.sym = Math.max(0.3, Math.min(1, typical * cam.s / 40));
      this.hits = [];
      const prims = [];
      const P = (p) => cam.project(p);
      const L = this.cam.size;  // scene size: symbols' world lengths are shares of it
      // ground points
      for (const [name, p] of this.data.ground) {
        const q = P(three(p));
        prims.push({ z: q[2], layer: 0, fn: () => this.groundSymbol(q) });
        this.hits.push([q[0], q[1], `ground point ${name} [${p.map((x) => +x.toPrecision(4)).join(", ")}]`]);
        if (this.labels) prims.push({ z: q[2], layer: 9, fn: () => this.label(q, name, "#555", -8, 16, "right") });
      }
      const shown = this.results.length ? this.results.map((r, i) => [r, i]).filter(([r]) => r.visible) : [[null, -1]];
      shown.forEach(([r, ri], k) => {
        const at = r ? this.poseAt(r, this.time) : { pose: this.initial, frame: 0, f: 0 };
        const F = this.frames(at.pose);
        const color = r ? r.color : "#1f5fa8", ink = k === 0 ? "#333333" : color;
        this.drawBodies(prims, F, color, k === 0);
        this.drawJoints(prims, F, ink, L, k === 0);
        this.drawSprings(prims, F, k === 0 ? "#2a7d2a" : color);
        this.drawDrives(prims, F, k === 0 ? "#c25b00" : color, L, r, at);
        if (r) for (const key of this.traces) {
          const path = this.path(ri, key), n = Math.min(at.frame + 1, path.length / 3);
          const pts = [];
          for (let i = 0; i < n; i++) pts.push(P([path[3 * i], path[3 * i + 1], path[3 * i + 2]]));
          const [bi, vi] = key.split(":").map(Number);
          pts.push(P(this.vertex(F, bi, vi)));
          prims.push({ z: -1e300, layer: 0.5, fn: () => this.polyline(pts, rgba(color, 0.6), 1) });
        }
      });
      if (this.dim === 3) prims.sort((a, b) => (a.layer >= 9) - (b.layer >= 9) || a.z - b.z || a.layer - b.layer);
      else prims.sort((a, b) => a.layer - b.layer);
      for (const p of prims) p.fn();
      this.overlays(W, H);
      this.draws++;
      this.drawMs = performance.now() - t0;
      if (this.master) {
        const i = this.nearest(this.time);
        if (+this.slider.value !== i) this.slider.value = i;
        this.timeText.textContent = this.timeLabel();
      }
    }

    timeLabel() {
      const ts = this.master, n = ts.length;
      const dt = n > 1 ? (ts[n - 1] - ts[0]) / (n - 1) : 1;
      const dec = Math.max(0, Math.min(9, Math.ceil(-Math.log10(dt) - 1e-9)));  // the frames' spacing resolved
      return `t = ${this.time.toFixed(dec)} s / ${ts[n - 1].toFixed(dec)} s`;
    }

    drawBodies(prims, F, color, first) {
      const cam = this.cam, light = unit([0.3, 0.5, 1]);
      this.data.bodies.forEach((b, bi) => {
        const ol = b.outline, W = (vi) => this.vertex(F, bi, vi);
        const V = [];
        for (let i = 0; i < b.verts.length; i++) V.push(W(i));
        const Q = V.map((v) => cam.project(v));
        const c = View.apply(F[bi], [0, 0, 0]), qc = cam.project(c);
        const dash = ol.kind === "box" ? [5, 3] : null;
        const tip = `body ${b.name} (${b.kind === "particle" ? "particle" : ol.kind === "box" ? "rigid, drawn as its inertia box" : "rigid"}, ${+b.mass.toPrecision(4)} kg)`;
        if (ol.kind === "dot") {
          prims.push({ z: qc[2], layer: 1, fn: () => this.dot(qc, 6, color, "#222") });
        } else if (ol.kind === "rod") {
          prims.push({ z: (Q[0][2] + Q[1][2]) / 2, layer: first ? 1 : 1.05, fn: () => this.rod(Q[0], Q[1], color, first) });
        } else if (this.dim === 2) {
          prims.push({ z: 0, layer: 1, fn: () => this.polygon(ol.faces[0].map((i) => Q[i]), rgba(color, 0.22), color, dash) });
        } else {
          for (const f of ol.faces) {
            const nrm = unit(cross(sub(V[f[1]], V[f[0]]), sub(V[f[2]], V[f[0]])));
            const shade = 0.12 + 0.2 * Math.abs(dot(nrm, unit(add(mul(cam.d, 1), light))));
            const z = f.reduce((s, i) => s + Q[i][2], 0) / f.length;
            prims.push({ z, layer: 1, fn: () => this.polygon(f.map((i) => Q[i]), rgba(color, shade), null, null) });
          }
          for (const [a, e] of ol.edges) {
            prims.push({ z: (Q[a][2] + Q[e][2]) / 2 + 1e-9 * cam.size, layer: 1.1, fn: () => this.line(Q[a], Q[e], color, 1.3, dash) });
          }
        }
        if (b.kind !== "particle") prims.push({ z: qc[2], layer: 1.5, fn: () => this.com(qc, color) });
        this.hits.push([qc[0], qc[1], tip]);
        for (const [name, vi] of b.points) {
          const q = Q[vi];
          prims.push({ z: q[2], layer: 2, fn: () => this.dot(q, 2.2, "#222", null) });
          this.hits.push([q[0], q[1], `point ${b.name}.${name}`]);
        }
        if (this.labels && first) prims.push({ z: qc[2], layer: 9, fn: () => this.label(qc, b.name, color, 8, -8) });
      });
    }

    drawJoints(prims, F, ink, L, first) {
      const cam = this.cam;
      this.data.joints.forEach((j) => {
        const pa = this.where(F, j.a), pb = this.where(F, j.b), qa = cam.project(pa), qb = cam.project(pb);
        const tip = `joint ${j.name} (${j.type}): ${j.body1} \u2013 ${j.body2}`;
        let axis = null;
        if (j.axis) axis = j.a.body < 0 ? three(j.axis) : unit(sub(View.apply(F[j.a.body], j.axis), View.apply(F[j.a.body], [0, 0, 0])));
        if (j.type === "distance") {
          prims.push({ z: (qa[2] + qb[2]) / 2, layer: 2.5, fn: () => { this.line(qa, qb, ink, 1.6, null); this.ring(qa, 3, ink); this.ring(qb, 3, ink); } });
          this.hits.push([(qa[0] + qb[0]) / 2, (qa[1] + qb[1]) / 2, tip]);
        } else if (j.type === "revolute" && !axis) {
          prims.push({ z: qa[2], layer: 3, fn: () => this.ring(qa, 4.5, ink) });
          this.hits.push([qa[0], qa[1], tip]);
        } else if (axis) {
          const h = 0.06 * L, r = 0.025 * L;
          const e0 = cam.project(add(pa, mul(axis, -h))), e1 = cam.project(add(pa, mul(axis, h)));
          prims.push({ z: qa[2], layer: 3, fn: () => this.line(e0, e1, ink, 1.2, [4, 3]) });
          const rings = j.type === "cylindrical" ? [-0.5 * h, 0.5 * h] : [0];
          for (const off of rings) {
            const c = add(pa, mul(axis, off));
            const pts = this.circle(c, axis, r, j.type === "prismatic" ? 4 : 24);
            prims.push({ z: cam.project(c)[2], layer: 3.1, fn: () => this.polygon(pts, rgba("#ffffff", 0.6), ink, null) });
          }
          this.hits.push([qa[0], qa[1], tip + ` (axis ${axis.map((x) => +x.toFixed(3)).join(", ")})`]);
        } else if (j.type === "spherical") {
          prims.push({ z: qa[2], layer: 3, fn: () => { this.dot(qa, 5.5, "#888", ink); this.dot([qa[0] - 1.5, qa[1] - 1.5], 1.6, "#fff", null); } });
          this.hits.push([qa[0], qa[1], tip]);
        } else {  // fixed
          prims.push({ z: qa[2], layer: 3, fn: () => { const g = this.ctx; const h = Math.max(1.5, 3.5 * this.sym); g.fillStyle = ink; g.fillRect(qa[0] - h, qa[1] - h, 2 * h, 2 * h); } });
          this.hits.push([qa[0], qa[1], tip]);
        }
        if (this.labels && first) prims.push({ z: qa[2], layer: 9, fn: () => this.label(qa, j.name, "#333", 7, 12) });
      });
    }

    drawSprings(prims, F, ink) {
      const cam = this.cam;
      this.data.springs.forEach((s) => {
        const qa = cam.project(this.where(F, s.a)), qb = cam.project(this.where(F, s.b));
        prims.push({ z: (qa[2] + qb[2]) / 2, layer: 2.4, fn: () => this.spring(qa, qb, ink, s.stiffness > 0, s.damping > 0) });
        const mid = [(qa[0] + qb[0]) / 2, (qa[1] + qb[1]) / 2, (qa[2] + qb[2]) / 2];
        this.hits.push([mid[0], mid[1], `spring ${s.name}: ${s.body1} \u2013 ${s.body2}, k = ${+s.stiffness.toPrecision(4)} N/m, c = ${+s.damping.toPrecision(4)} N s/m`]);
        if (this.labels) prims.push({ z: mid[2], layer: 9, fn: () => this.label(mid, s.name, ink, 6, -6) });
      });
    }

    drawDrives(prims, F, ink, L, r, at) {
      const cam = this.cam;
      let fi = 0;
      this.data.drives.forEach((d) => {
        if (d.kind === "torque" || (d.kind === "actuator" && d.load === "torque")) {
          let c, axis;
          if (d.kind === "torque") { c = View.apply(F[d.body], [0, 0, 0]); axis = d.axis ? three(d.axis) : [0, 0, 1]; } else {
            const j = this.data.joints[d.joint];
            c = this.where(F, j.a);
            axis = j.axis ? (j.a.body < 0 ? three(j.axis) : unit(sub(View.apply(F[j.a.body], j.axis), View.apply(F[j.a.body], [0, 0, 0])))) : [0, 0, 1];
          }
          const pts = this.circle(c, axis, 0.045 * L, 28).slice(0, 22), q = cam.project(c);
          prims.push({ z: q[2], layer: 4, fn: () => { this.polyline(pts, ink, 1.6); this.head(pts[pts.length - 2], pts[pts.length - 1], ink); } });
          this.hits.push([pts[11][0], pts[11][1], `${d.kind === "torque" ? "torque" : "actuator (torque)"} ${d.name}`]);
        } else if (d.kind === "actuator") {  // a force along the joint's axis
          const j = this.data.joints[d.joint], c = this.where(F, j.a);
          const axis = j.axis ? (j.a.body < 0 ? three(j.axis) : unit(sub(View.apply(F[j.a.body], j.axis), View.apply(F[j.a.body], [0, 0, 0])))) : [1, 0, 0];
          const a0 = cam.project(add(c, mul(axis, -0.09 * L))), a1 = cam.project(add(c, mul(axis, 0.09 * L)));
          prims.push({ z: cam.project(c)[2], layer: 4, fn: () => { this.line(a0, a1, ink, 1.6, null); this.head(a0, a1, ink); this.head(a1, a0, ink); } });
          this.hits.push([a1[0], a1[1], `actuator (force along the axis of ${j.name}) ${d.name}`]);
        } else {  // an applied force: direction at this time, fixed arrow length
          const p = this.where(F, d.at), q = cam.project(p);
          let v = [0, 0, 0];
          if (r && r.forces) {
            const n = this.nforces * this.dim, o = at.frame * n + fi * this.dim;
            v = three(Array.from(r.forces.slice(o, o + this.dim)));
          } else v = three(d.value0);
          const q1 = cam.project(add(p, v)), dx = q1[0] - q[0], dy = q1[1] - q[1], m = Math.hypot(dx, dy);
          if (m > 0) {
            const tip = [q[0] + 40 * dx / m, q[1] + 40 * dy / m];
            prims.push({ z: q[2], layer: 4, fn: () => { this.line(q, tip, ink, 1.8, null); this.head(q, tip, ink); } });
          }
          this.hits.push([q[0], q[1], `force ${d.name}: [${v.slice(0, this.dim).map((x) => +x.toPrecision(4)).join(", ")}] N`]);
          fi++;
        }
      });
    }

    // world circle (as projected points) about axis through c
    circle(c, axis, r, n) {
      const a = unit(axis), ref = Math.abs(a[0]) < 0.9 ? [1, 0, 0] : [0, 1, 0];
      const u = unit(cross(a, ref)), v = cross(a, u), out = [];
      for (let i = 0; i <= n; i++) {
        const th = 2 * Math.PI * i / n;
        out.push(this.cam.project(add(c, add(mul(u, r * Math.cos(th)), mul(v, r * Math.sin(th))))));
      }
      return out;
    }

    // ---- primitives ---------------------------------------------------------------------------
    line(a, b, color, w, dash) {
      const g = this.ctx;
      g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]);
      g.strokeStyle = color; g.lineWidth = w; g.setLineDash(dash || []); g.stroke(); g.setLineDash([]);
    }
    polyline(pts, color, w) {
      if (pts.length < 2) return;
      const g = this.ctx;
      g.beginPath(); g.moveTo(pts[0][0], pts[0][1]);
      for (let i = 1; i < pts.length; i++) g.lineTo(pts[i][0], pts[i][1]);
      g.strokeStyle = color; g.lineWidth = w; g.lineJoin = "round"; g.stroke();
    }
    polygon(pts, fill, stroke, dash) {
      const g = this.ctx;
      g.beginPath(); g.moveTo(pts[0][0], pts[0][1]);
      for (let i = 1; i < pts.length; i++) g.lineTo(pts[i][0], pts[i][1]);
      g.closePath();
      if (fill) { g.fillStyle = fill; g.fill(); }
      if (stroke) { g.strokeStyle = stroke; g.lineWidth = 1.5; g.setLineDash(dash || []); g.stroke(); g.setLineDash([]); }
    }
    rod(a, b, color, first) {  // the first result's rods wide and light, the others' thin on top
      const g = this.ctx, w = Math.max(1.5, 6 * this.sym);
      g.lineCap = "round";
      if (first) {
        this.line(a, b, "#222", w + 2, null);
        this.line(a, b, color, w, null);
        this.line(a, b, rgba("#ffffff", 0.55), w, null);
      } else this.line(a, b, color, Math.max(1.2, 0.45 * w), null);
      g.lineCap = "butt";
    }
    dot(q, r, fill, stroke) {  // r in pixels at full symbol size
      const g = this.ctx;
      g.beginPath(); g.arc(q[0], q[1], Math.max(1, r * this.sym), 0, 2 * Math.PI);
      if (fill) { g.fillStyle = fill; g.fill(); }
      if (stroke) { g.strokeStyle = stroke; g.lineWidth = 1.2; g.stroke(); }
    }
    ring(q, r, ink) { this.dot(q, r, "#ffffff", ink); }
    com(q, color) {
      const g = this.ctx, r = Math.max(1, 3.5 * this.sym);
      this.dot(q, 3.5, "#ffffff", color);
      g.beginPath(); g.moveTo(q[0] - r, q[1]); g.lineTo(q[0] + r, q[1]); g.moveTo(q[0], q[1] - r); g.lineTo(q[0], q[1] + r);
      g.strokeStyle = color; g.lineWidth = 1; g.stroke();
    }
    head(a, b, color) {  // an arrowhead at b, pointing from a
      const g = this.ctx, dx = b[0] - a[0], dy = b[1] - a[1], m = Math.hypot(dx, dy) || 1, ux = dx / m, uy = dy / m;
      g.beginPath(); g.moveTo(b[0], b[1]);
      g.lineTo(b[0] - 8 * ux + 4 * uy, b[1] - 8 * uy - 4 * ux); g.lineTo(b[0] - 8 * ux - 4 * uy, b[1] - 8 * uy + 4 * ux);
      g.closePath(); g.fillStyle = color; g.fill();
    }
    spring(a, b, ink, coil, dashpot) {
      const g = this.ctx, dx = b[0] - a[0], dy = b[1] - a[1], m = Math.hypot(dx, dy) || 1;
      const nx = -dy / m, ny = dx / m, n = 12;
      g.beginPath(); g.moveTo(a[0], a[1]);
      if (coil) {
        for (let i = 1; i < n; i++) {
          const f = 0.15 + 0.7 * (i - 0.5) / (n - 1), s = (i % 2 ? 5 : -5) * Math.max(0.4, this.sym);
          g.lineTo(a[0] + f * dx + s * nx, a[1] + f * dy + s * ny);
        }
      }
      g.lineTo(b[0], b[1]);
      g.strokeStyle = ink; g.lineWidth = 1.4; g.stroke();
      if (dashpot) {
        const cx = a[0] + 0.5 * dx, cy = a[1] + 0.5 * dy;
        g.save(); g.translate(cx, cy); g.rotate(Math.atan2(dy, dx));
        g.fillStyle = "#ffffff"; g.fillRect(-6, -4, 12, 8); g.strokeRect(-6, -4, 12, 8);
        g.restore();
      }
    }
    groundSymbol(q) {
      const g = this.ctx, k = Math.max(0.4, this.sym);
      g.save(); g.translate(q[0], q[1]); g.scale(k, k);
      g.beginPath(); g.moveTo(0, 0); g.lineTo(-7, 10); g.lineTo(7, 10); g.closePath();
      g.fillStyle = "#dddddd"; g.fill(); g.strokeStyle = "#555"; g.lineWidth = 1.2; g.stroke();
      g.beginPath();
      for (let x = -6; x <= 6; x += 4) { g.moveTo(x, 10); g.lineTo(x - 3, 14); }
      g.stroke();
      g.restore();
    }
    label(q, text, color, dx, dy, align) {
      const g = this.ctx;
      g.font = "11px system-ui, sans-serif";
      g.textAlign = align || "left";
      g.lineWidth = 3; g.strokeStyle = "rgba(255,255,255,0.85)"; g.strokeText(text, q[0] + dx, q[1] + dy);
      g.fillStyle = color; g.fillText(text, q[0] + dx, q[1] + dy);
      g.textAlign = "left";
    }

    overlays(W, H) {
      const g = this.ctx, cam = this.cam;
      g.font = "12px system-ui, sans-serif";
      g.fillStyle = "#222";
      if (this.master) g.fillText(this.timeLabel(), 10, 18);
      // scale bar: 1, 2 or 5 x 10^k m, about a fifth of the width (perspective: at the target's depth)
      const len = niceStep(W / 5 / cam.s), px = len * cam.s, x0 = 14, y0 = H - 14;
      g.strokeStyle = "#222"; g.lineWidth = 2;
      g.beginPath(); g.moveTo(x0, y0 - 5); g.lineTo(x0, y0); g.lineTo(x0 + px, y0); g.lineTo(x0 + px, y0 - 5); g.stroke();
      g.fillText(fmtLength(len) + (cam.perspective && this.dim === 3 ? " (at the centre)" : ""), x0 + 4, y0 - 7);
      // axes: a triad in the corner, turned with the camera
      const ox = W - 46, oy = H - 40;
      const axes = this.dim === 3 ? [[1, 0, 0, "x", "#c0392b"], [0, 1, 0, "y", "#27ae60"], [0, 0, 1, "z", "#2c66c9"]] : [[1, 0, 0, "x", "#c0392b"], [0, 1, 0, "y", "#27ae60"]];
      for (const [ax, ay, az, name, col] of axes) {
        const v = [ax, ay, az], sx = dot(v, cam.r) * 24, sy = -dot(v, cam.u) * 24;
        const tip = [ox + sx, oy + sy];
        if (Math.hypot(sx, sy) > 2) { this.line([ox, oy], tip, col, 2, null); this.head([ox, oy], tip, col); }
        g.fillStyle = col; g.fillText(name, tip[0] + (sx >= 0 ? 3 : -10), tip[1] + (sy >= 0 ? 11 : -3));
      }
      // gravity
      const gv = three(this.data.gravity), gm = norm(gv);
      if (gm > 0) {
        const sx = dot(gv, cam.r) / gm * 22, sy = -dot(gv, cam.u) / gm * 22, cx = W - 30, cy = 40;
        if (Math.hypot(sx, sy) > 2) { const a = [cx - sx / 2, cy - sy / 2], b = [cx + sx / 2, cy + sy / 2]; this.line(a, b, "#666", 1.6, null); this.head(a, b, "#666"); }
        g.fillStyle = "#666"; g.fillText(`g ${+gm.toPrecision(3)} m/s\u00B2`, W - 110, 18);
      }
      // legend
      let y = this.master ? 36 : 18;
      for (const r of this.results) {
        if (!r.visible) continue;
        g.fillStyle = r.color; g.fillRect(10, y - 9, 12, 10);
        g.fillStyle = "#222"; g.fillText(r.label, 28, y);
        y += 16;
      }
    }

    hover(e) {
      const rect = this.canvas.getBoundingClientRect(), x = e.clientX - rect.left, y = e.clientY - rect.top;
      let bd = 12;
      const hits = this.hits || [];
      for (const h of hits) bd = Math.min(bd, Math.hypot(h[0] - x, h[1] - y));
      // everything drawn there (a joint, the points it joins, a ground point), joints first
      const near = hits.filter((h) => Math.hypot(h[0] - x, h[1] - y) <= bd + 1.5).map((h) => h[2]);
      if (!near.length || bd >= 12) { this.tip.style.display = "none"; return; }
      const rank = (t) => (t.startsWith("joint") ? 0 : t.startsWith("body") ? 2 : 1);
      this.tip.textContent = [...new Set(near)].sort((a, b) => rank(a) - rank(b)).slice(0, 6).join("\n");
      this.tip.style.display = "block";
      this.tip.style.left = Math.min(x + 12, rect.width - 180) + "px";
      this.tip.style.top = (y + 12) + "px";
    }
  }

  window.TwinbodyView = {
    views: [],
    mount(root, data) {
      try {
        const v = new View(root, data);
        this.views.push(v);
        root.twinbodyView = v;
        return v;
      } catch (err) {
        root.textContent = "the mechanism view could not be drawn: " + err;
        throw err;
      }
    },
  };
})();
