/* sdreapf viewer: draws the data document of sdreapf.viz.viewer.data (format "sdreapf-view/2")
   with the global THREE (three-viewer.min.js). Plain ES2020, no network access. World frame: z up. */
(function () {
  "use strict";
  const doc = JSON.parse(document.getElementById("sdreapf-data").textContent);
  const $ = (id) => document.getElementById(id);
  const SVGNS = "http://www.w3.org/2000/svg";
  const RED = "#d62728", ORANGE = "#ff7f0e";

  function decode(entry) {
    if (!entry) return null;
    const bin = atob(entry.b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Float32Array(bytes.buffer);
  }
  const fmt = (v, digits = 3) => (v === null || v === undefined || !isFinite(v) ? "n/a" : Number(v).toPrecision(digits));
  const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);

  // --- header ------------------------------------------------------------------------------
  const S = doc.summary || {};
  $("title").innerHTML = esc(doc.title) + ` <span class="badge ${esc(S.outcome || S.status || "")}">${esc(S.outcome || S.status || "")}</span>`;
  const facts = [];
  if (S.status) facts.push(`status ${esc(S.status)}`);
  if (S.n_agents !== undefined) facts.push(`${S.n_agents} robots`);
  if (S.controllers && S.controllers.length) facts.push(`controller ${esc(S.controllers.join(", "))}`);
  if (S.min_distance_m !== undefined && S.min_distance_m !== null) facts.push(`min surface distance ${fmt(S.min_distance_m, 4)} m at ${fmt(S.t_min_distance_s, 4)} s`);
  if (S.contacts) facts.push(`${S.contacts} contact episode(s), first at ${fmt(S.first_collision_s, 4)} s`);
  if (S.arrived_all !== undefined && S.arrived_all !== null) facts.push(S.arrived_all ? "all arrived" : "not all arrived");
  if (S.message) facts.push(esc(S.message));
  $("facts").innerHTML = facts.join(" &middot; ");
  // a big team's page is thinned (sdreapf.viz.viewer.data): say how, under the facts
  if (doc.thinning) {
    const note = document.createElement("div");
    note.id = "thinning";
    note.className = "facts";
    note.textContent = doc.thinning.text;
    $("facts").after(note);
  }

  const F = doc.frames;
  const t = decode(doc.t) || new Float32Array(0);
  const agents = doc.agents.map((a) => ({
    ...a,
    pathArr: decode(a.path),
    posArr: a.kind === "rotorcraft" ? (a.position ? decode(a.position) : decode(a.path)) : null,
    attArr: a.kind === "rotorcraft" ? decode(a.attitude) : null,
    linkArr: a.kind === "planar-chain" ? decode(a.links) : null,
    nPoints: a.kind === "planar-chain" ? a.links.shape[1] : 0,
    // a links robot: per frame each shape's ends a, b (F, k, 2, 3), and its rotorcraft part's pose
    endArr: a.kind === "links" ? decode(a.ends) : null,
    nShapes: a.kind === "links" ? a.labels.length : 0,
    vehPosArr: a.kind === "links" && a.rotorcraft ? decode(a.rotorcraft.position) : null,
    vehAttArr: a.kind === "links" && a.rotorcraft ? decode(a.rotorcraft.attitude) : null,
    nearArr: decode(a.nearest),
    obstArr: decode(a.nearest_obstacle),
    chan: Object.fromEntries(Object.entries(a.channels || {}).map(([k, v]) => [k, decode(v)])),
  }));
  const dist = doc.distance;
  const minArr = dist ? decode(dist.minimum) : null;
  const pairArr = dist ? decode(dist.closest_pair) : null;
  // recorded shapes: the team's closest shape pair per frame, its closest points and distance
  const shapePairs = dist && dist.shapes ? { labels: dist.shapes.labels, which: decode(dist.shapes.closest), points: decode(dist.shapes.points), low: decode(dist.shapes.minimum) } : null;

  if (!F || !window.THREE) {
    $("message").style.display = "flex";
    $("message").textContent = !window.THREE ? "three.js did not load." : `No samples were recorded (${S.status || "no data"}).`;
    window.sdreapfViewer = { ready: true, nFrames: 0, frame: 0, setFrame() {} };
    document.body.dataset.ready = "1";
    return;
  }

  // --- cues --------------------------------------------------------------------------------
  function cue(a, k) {
    if (!dist) return 0;
    const d = a.nearArr ? a.nearArr[k] : NaN;
    const o = a.obstArr ? a.obstArr[k] : NaN;
    const hit = dist.contact_m + dist.margin_m;
    if (d < hit || o < dist.margin_m) return 2;
    if (d < hit + dist.near_m || o < dist.margin_m + dist.near_m) return 1;
    return 0;
  }

  // --- 3-D scene ---------------------------------------------------------------------------
  const T = window.THREE;
  const view = $("view");
  const renderer = new T.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
  renderer.setClearColor(0xfbfbfc, 1);
  view.insertBefore(renderer.domElement, view.firstChild);
  const scene = new T.Scene();
  // bounds: everything drawn (clips infinite obstacles, sets the far plane); focus: what the cameras frame
  const [lo, hi] = doc.bounds;
  const [flo, fhi] = doc.focus || doc.bounds;
  const centre = new T.Vector3((flo[0] + fhi[0]) / 2, (flo[1] + fhi[1]) / 2, (flo[2] + fhi[2]) / 2);
  const span = Math.max(fhi[0] - flo[0], fhi[1] - flo[1], fhi[2] - flo[2], 0.2);
  const whole = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], span);
  const camera = new T.PerspectiveCamera(40, 1, span / 500, whole * 20 + span * 20);
  camera.up.set(0, 0, 1);
  const controls = new T.OrbitControls(camera, renderer.domElement);
  controls.enableDamping = false;
  scene.add(new T.HemisphereLight(0xffffff, 0x8a8f99, 1.6));
  const sun = new T.DirectionalLight(0xffffff, 1.4);
  sun.position.set(centre.x + span, centre.y - span, centre.z + 2 * span);
  scene.add(sun);

  // floor grid at the lowest point (or the ground obstacle), in the x-y plane
  const ground = (doc.obstacles || []).find((o) => o.kind === "ground");
  const floorZ = ground ? ground.z_m : Math.min(lo[2], flo[2]) - 0.02 * span;
  const step = Math.pow(10, Math.floor(Math.log10(span / 2)));
  const gridSize = Math.ceil((span * 1.6) / step) * step;
  const grid = new T.GridHelper(gridSize, Math.round(gridSize / step), 0xb8bcc6, 0xdfe2e8);
  grid.rotation.x = Math.PI / 2;
  grid.position.set(Math.round(centre.x / step) * step, Math.round(centre.y / step) * step, floorZ);
  scene.add(grid);

  // obstacles
  const obstacleMat = new T.MeshLambertMaterial({ color: 0x8c8f96, transparent: true, opacity: 0.35, depthWrite: false, side: T.DoubleSide });
  const clampZ = (v, fallback) => (v === null || v === undefined || !isFinite(v) ? fallback : v);
  for (const o of doc.obstacles || []) {
    let mesh = null;
    if (o.kind === "sphere") {
      mesh = new T.Mesh(new T.SphereGeometry(o.radius_m, 32, 16), obstacleMat);
      mesh.position.set(o.centre_m[0], o.centre_m[1], o.centre_m[2] || 0);
    } else if (o.kind === "cylinder") {
      const za = Math.max(clampZ(o.z_min_m, floorZ), floorZ), zb = clampZ(o.z_max_m, hi[2] + 0.2 * span);
      mesh = new T.Mesh(new T.CylinderGeometry(o.radius_m, o.radius_m, Math.max(zb - za, 1e-3), 32), obstacleMat);
      mesh.rotation.x = Math.PI / 2;
      mesh.position.set(o.centre_m[0], o.centre_m[1], (za + zb) / 2);
    } else if (o.kind === "box") {
      const a = o.min_m.map((v, i) => clampZ(v, i === 2 ? floorZ : lo[i] - span)), b = o.max_m.map((v, i) => clampZ(v, hi[i] + span));
      mesh = new T.Mesh(new T.BoxGeometry(b[0] - a[0], b[1] - a[1], (b[2] || 0) - (a[2] || 0) || 1e-3), obstacleMat);
      mesh.position.set((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, ((a[2] || 0) + (b[2] || 0)) / 2);
    } else if (o.kind === "ground") {
      mesh = new T.Mesh(new T.PlaneGeometry(gridSize, gridSize), new T.MeshLambertMaterial({ color: 0xc8b89a, transparent: true, opacity: 0.25, depthWrite: false, side: T.DoubleSide }));
      mesh.position.set(grid.position.x, grid.position.y, o.z_m - 1e-4 * span);
    }
    if (mesh) scene.add(mesh);
  }

  // robots
  const Y = new T.Vector3(0, 1, 0);
  const markSize = Math.max(0.02 * span, 0.02);
  const paths = [], goals = [], spheres = [];
  // a rotorcraft (rc: rotors, arm_length_m, rotor_radius_m) into group: rc.rotors arms of rc.arm_length_m, arm i at
  // i 2 pi / rotors from body +x, a rotor of rc.rotor_radius_m at each tip, and a hub
  function addRotorcraft(body, group, rc, mat, color) {
    const arm = rc.arm_length_m, prop = rc.rotor_radius_m;
    const rod = new T.CylinderGeometry(0.06 * prop, 0.06 * prop, arm, 8);
    const ring = new T.TorusGeometry(prop, 0.05 * prop, 6, 28);
    const disc = new T.CircleGeometry(prop, 28);
    const discMat = new T.MeshBasicMaterial({ color, transparent: true, opacity: 0.18, side: T.DoubleSide, depthWrite: false });
    body.discMat = discMat;
    body.rotors = rc.rotors;
    for (let i = 0; i < rc.rotors; i++) {
      const ang = (i * 2 * Math.PI) / rc.rotors;
      const m = new T.Mesh(rod, mat);
      m.position.set((arm / 2) * Math.cos(ang), (arm / 2) * Math.sin(ang), 0);
      m.rotation.z = ang - Math.PI / 2;
      group.add(m);
      const r = new T.Mesh(ring, mat);
      r.position.set(arm * Math.cos(ang), arm * Math.sin(ang), 0.02 * arm);
      group.add(r);
      const d = new T.Mesh(disc, discMat);
      d.position.copy(r.position);
      group.add(d);
    }
    group.add(new T.Mesh(new T.CylinderGeometry(0.3 * arm, 0.3 * arm, 0.15 * arm, 16).rotateX(Math.PI / 2), mat));
  }
  const bodies = agents.map((a) => {
    const color = new T.Color(a.color);
    const mat = new T.MeshStandardMaterial({ color, roughness: 0.55, metalness: 0.1 });
    const body = { a, mat, group: new T.Group(), base: color.clone() };
    if (a.kind === "rotorcraft") {
      // the recorded drawing: a rotorcraft posed by its position and attitude states
      addRotorcraft(body, body.group, a, mat, color);
      scene.add(body.group);
    } else if (a.kind === "links") {
      // the recorded shapes: shape i a cylinder of a.shape_radius_m[i] between its ends with a ball at each (a ball alone where the ends meet);
      // the rotorcraft's protective sphere translucent, shown like the other protective spheres
      body.protMat = new T.MeshBasicMaterial({ color, transparent: true, opacity: 0.12, depthWrite: false });
      body.shapes = a.labels.map((label, i) => {
        const r = Math.max(a.shape_radius_m[i], 0.002 * span), prot = !!(a.protective && a.protective[i]);
        const m = prot ? body.protMat : mat;
        const shape = {
          prot,
          cyl: new T.Mesh(new T.CylinderGeometry(r, r, 1, 20, 1, true), m),
          endA: new T.Mesh(new T.SphereGeometry(r, prot ? 28 : 16, prot ? 16 : 10), m),
          endB: new T.Mesh(new T.SphereGeometry(r, 16, 10), m),
        };
        for (const part of [shape.cyl, shape.endA, shape.endB]) scene.add(part);
        return shape;
      });
      if (a.rotorcraft) {
        addRotorcraft(body, body.group, a.rotorcraft, mat, color);
        scene.add(body.group);
      }
    } else if (a.kind === "planar-chain") {
      // the recorded drawing: a.nPoints - 1 links of a.link_radius_m from the base, the tool a ball of a.tool_radius_m
      const rl = a.link_radius_m;
      const linkIndex = Array.from({ length: a.nPoints - 1 }, (_, i) => i);
      body.links = linkIndex.map(() => {
        const m = new T.Mesh(new T.CylinderGeometry(rl, rl, 1, 16), mat);
        scene.add(m);
        return m;
      });
      body.joints = linkIndex.map((i) => {
        const m = new T.Mesh(new T.SphereGeometry(rl * (i === 0 ? 1.8 : 1.3), 16, 10), i === 0 ? new T.MeshStandardMaterial({ color: 0x333333 }) : mat);
        scene.add(m);
        return m;
      });
      body.tip = new T.Mesh(new T.SphereGeometry(a.tool_radius_m, 20, 12), mat);
      scene.add(body.tip);
    } else {
      body.group.add(new T.Mesh(new T.SphereGeometry(Math.max(a.radius_m * 0.35, markSize * 0.5), 20, 12), mat));
      scene.add(body.group);
    }
    if (a.radius_m) {
      const sm = new T.MeshBasicMaterial({ color, transparent: true, opacity: 0.12, depthWrite: false });
      const s = new T.Mesh(new T.SphereGeometry(a.radius_m, 28, 16), sm);
      s.visible = false;
      scene.add(s);
      body.sphere = s;
      spheres.push(s);
    }
    // path so far: the whole path in one buffer, drawn up to the current frame
    const g = new T.BufferGeometry();
    g.setAttribute("position", new T.BufferAttribute(a.pathArr, 3));
    g.setDrawRange(0, 1);
    const line = new T.Line(g, new T.LineBasicMaterial({ color }));
    line.frustumCulled = false;
    scene.add(line);
    paths.push(line);
    body.path = line;
    // start (dot) and goal (cross)
    const start = new T.Mesh(new T.SphereGeometry(markSize * 0.35, 12, 8), new T.MeshBasicMaterial({ color }));
    start.position.set(a.pathArr[0], a.pathArr[1], a.pathArr[2]);
    scene.add(start);
    if (a.goal) {
      const s = markSize * 0.6, [gx, gy, gz] = a.goal;
      const cg = new T.BufferGeometry();
      cg.setAttribute("position", new T.Float32BufferAttribute([gx - s, gy - s, gz, gx + s, gy + s, gz, gx - s, gy + s, gz, gx + s, gy - s, gz, gx, gy, gz - s, gx, gy, gz + s], 3));
      const cross = new T.LineSegments(cg, new T.LineBasicMaterial({ color }));
      scene.add(cross);
      goals.push(cross);
    }
    return body;
  });
  // a thinned page's crowd: dots at their collision points, paths so far and goals, one geometry each
  const crowd = doc.crowd ? (() => {
    const c = doc.crowd, M = c.names.length, P = decode(c.path), G = decode(c.goals), Fc = c.frames.length;
    const rgb = new Float32Array(3 * M);
    c.colors.forEach((hex, i) => { const col = new T.Color(hex); rgb.set([col.r, col.g, col.b], 3 * i); });
    const dotGeom = new T.BufferGeometry();
    dotGeom.setAttribute("position", new T.BufferAttribute(new Float32Array(3 * M), 3));
    dotGeom.setAttribute("color", new T.BufferAttribute(rgb, 3));
    const dots = new T.Points(dotGeom, new T.PointsMaterial({ size: Math.max(2 * c.radius_m, markSize), vertexColors: true, sizeAttenuation: true }));
    dots.frustumCulled = false;
    scene.add(dots);
    // paths: segment j of every robot (crowd frames j to j + 1) time-major, so that the first j blocks are the paths up to crowd frame j;
    // a tail from the last crowd frame to the current place
    const seg = new Float32Array(Math.max(Fc - 1, 0) * M * 6), segRgb = new Float32Array(seg.length);
    for (let j = 0; j + 1 < Fc; j++) for (let i = 0; i < M; i++) {
      const o = 6 * (j * M + i);
      seg.set(P.subarray(3 * (j * M + i), 3 * (j * M + i) + 3), o);
      seg.set(P.subarray(3 * ((j + 1) * M + i), 3 * ((j + 1) * M + i) + 3), o + 3);
      segRgb.set(rgb.subarray(3 * i, 3 * i + 3), o);
      segRgb.set(rgb.subarray(3 * i, 3 * i + 3), o + 3);
    }
    const lineGeom = new T.BufferGeometry();
    lineGeom.setAttribute("position", new T.BufferAttribute(seg, 3));
    lineGeom.setAttribute("color", new T.BufferAttribute(segRgb, 3));
    lineGeom.setDrawRange(0, 0);
    const lines = new T.LineSegments(lineGeom, new T.LineBasicMaterial({ vertexColors: true, transparent: true, opacity: 0.6 }));
    lines.frustumCulled = false;
    scene.add(lines);
    paths.push(lines);
    const tailRgb = new Float32Array(6 * M);
    for (let i = 0; i < M; i++) { tailRgb.set(rgb.subarray(3 * i, 3 * i + 3), 6 * i); tailRgb.set(rgb.subarray(3 * i, 3 * i + 3), 6 * i + 3); }
    const tailGeom = new T.BufferGeometry();
    tailGeom.setAttribute("position", new T.BufferAttribute(new Float32Array(6 * M), 3));
    tailGeom.setAttribute("color", new T.BufferAttribute(tailRgb, 3));
    const tail = new T.LineSegments(tailGeom, lines.material);
    tail.frustumCulled = false;
    scene.add(tail);
    paths.push(tail);
    // goals: a cross of three segments per robot
    const s = markSize * 0.6, cross = new Float32Array(18 * M), crossRgb = new Float32Array(18 * M);
    for (let i = 0; i < M; i++) {
      const [gx, gy, gz] = [G[3 * i], G[3 * i + 1], G[3 * i + 2]];
      cross.set([gx - s, gy - s, gz, gx + s, gy + s, gz, gx - s, gy + s, gz, gx + s, gy - s, gz, gx, gy, gz - s, gx, gy, gz + s], 18 * i);
      for (let v = 0; v < 6; v++) crossRgb.set(rgb.subarray(3 * i, 3 * i + 3), 18 * i + 3 * v);
    }
    const goalGeom = new T.BufferGeometry();
    goalGeom.setAttribute("position", new T.BufferAttribute(cross, 3));
    goalGeom.setAttribute("color", new T.BufferAttribute(crossRgb, 3));
    const goalMarks = new T.LineSegments(goalGeom, new T.LineBasicMaterial({ vertexColors: true }));
    goalMarks.frustumCulled = false;
    scene.add(goalMarks);
    goals.push(goalMarks);
    // team place -> crowd slot (the robots in full are found in doc.thinning.detailed)
    const slot = new Map(c.index.map((team, i) => [team, i]));
    // the place of crowd robot i at page frame k: straight between the crowd frames around k (in time)
    function at(i, k, out) {
      let j = 0;
      while (j + 1 < Fc && c.frames[j + 1] <= k) j++;
      const a = 3 * (j * M + i);
      if (j + 1 >= Fc || c.frames[j] === k) return out.set(P[a], P[a + 1], P[a + 2]);
      const b = 3 * ((j + 1) * M + i), ta = t[c.frames[j]], tb = t[c.frames[j + 1]];
      const w = tb > ta ? (t[k] - ta) / (tb - ta) : 0;
      return out.set(P[a] + w * (P[b] - P[a]), P[a + 1] + w * (P[b + 1] - P[a + 1]), P[a + 2] + w * (P[b + 2] - P[a + 2]));
    }
    function place(k) {
      let j = 0;
      while (j + 1 < Fc && c.frames[j + 1] <= k) j++;
      const D = dotGeom.attributes.position.array, L = tailGeom.attributes.position.array, v = new T.Vector3();
      for (let i = 0; i < M; i++) {
        at(i, k, v);
        D.set([v.x, v.y, v.z], 3 * i);
        L.set(P.subarray(3 * (j * M + i), 3 * (j * M + i) + 3), 6 * i);
        L.set([v.x, v.y, v.z], 6 * i + 3);
      }
      dotGeom.attributes.position.needsUpdate = true;
      tailGeom.attributes.position.needsUpdate = true;
      lineGeom.setDrawRange(0, 2 * M * j);
    }
    return { M, slot, at, place };
  })() : null;
  // the robot at team place i (the pairs' a and b): drawn in full (an agent) or a dot of the crowd
  const detailedAt = doc.thinning ? new Map(doc.thinning.detailed.map((team, i) => [team, i])) : null;
  function teamPoint(i, k, out) {
    if (!detailedAt) return refPoint(agents[i], k, out);
    return detailedAt.has(i) ? refPoint(agents[detailedAt.get(i)], k, out) : crowd.at(crowd.slot.get(i), k, out);
  }
  // the closest pair at the current frame, joined by a segment
  const pairGeom = new T.BufferGeometry();
  pairGeom.setAttribute("position", new T.BufferAttribute(new Float32Array(6), 3));
  const pairLine = new T.Line(pairGeom, new T.LineBasicMaterial({ color: 0x222222 }));
  pairLine.frustumCulled = false;
  scene.add(pairLine);

  const cueColor = [null, new T.Color(ORANGE), new T.Color(RED)];
  const tmpA = new T.Vector3(), tmpB = new T.Vector3();
  function refPoint(a, k, out) {
    return out.set(a.pathArr[3 * k], a.pathArr[3 * k + 1], a.pathArr[3 * k + 2]);
  }
  function placeBodies(k) {
    for (const b of bodies) {
      const a = b.a;
      const c = cue(a, k);
      b.mat.color.copy(c ? cueColor[c] : b.base);
      b.mat.emissive.setHex(c === 2 ? 0x550000 : 0x000000);
      if (a.kind === "rotorcraft") {
        const p = a.posArr, q = a.attArr;
        b.group.position.set(p[3 * k], p[3 * k + 1], p[3 * k + 2]);
        b.group.rotation.set(q[3 * k], q[3 * k + 1], q[3 * k + 2], "ZYX"); // R = Rz(psi) Ry(theta) Rx(phi)
        b.group.visible = isFinite(p[3 * k]);
      } else if (a.kind === "links") {
        const E = a.endArr, o = 6 * a.nShapes * k;
        for (let i = 0; i < a.nShapes; i++) {
          const sh = b.shapes[i], q = o + 6 * i;
          const pa = tmpA.set(E[q], E[q + 1], E[q + 2]), pb = tmpB.set(E[q + 3], E[q + 4], E[q + 5]);
          const ok = isFinite(pa.x + pa.y + pa.z + pb.x + pb.y + pb.z);
          const shown = ok && (!sh.prot || $("show-spheres").checked || c === 2);
          sh.endA.position.copy(pa);
          sh.endB.position.copy(pb);
          const dir = pb.clone().sub(pa), len = dir.length();
          sh.cyl.position.addVectors(pa, pb).multiplyScalar(0.5);
          sh.cyl.scale.set(1, Math.max(len, 1e-6), 1);
          if (len > 0) sh.cyl.quaternion.setFromUnitVectors(Y, dir.normalize());
          sh.endA.visible = shown;
          sh.endB.visible = sh.cyl.visible = shown && len > 1e-9;
        }
        if (b.protMat) {
          b.protMat.color.copy(c ? cueColor[c] : b.base);
          b.protMat.opacity = c === 2 ? 0.32 : c === 1 ? 0.22 : 0.12;
        }
        if (a.rotorcraft) {
          const p = a.vehPosArr, q = a.vehAttArr;
          b.group.position.set(p[3 * k], p[3 * k + 1], p[3 * k + 2]);
          b.group.rotation.set(q[3 * k], q[3 * k + 1], q[3 * k + 2], "ZYX"); // R = Rz(psi) Ry(theta) Rx(phi)
          b.group.visible = isFinite(p[3 * k]);
        }
      } else if (a.kind === "planar-chain") {
        const L = a.linkArr, n = a.nPoints, o = 3 * n * k;
        const pts = Array.from({ length: n }, (_, j) => new T.Vector3(L[o + 3 * j], L[o + 3 * j + 1], L[o + 3 * j + 2]));
        for (let j = 0; j < n - 1; j++) {
          const m = b.links[j], dir = tmpA.subVectors(pts[j + 1], pts[j]);
          const len = dir.length();
          m.position.addVectors(pts[j], pts[j + 1]).multiplyScalar(0.5);
          m.scale.set(1, Math.max(len, 1e-6), 1);
          if (len > 0) m.quaternion.setFromUnitVectors(Y, dir.normalize());
          b.joints[j].position.copy(pts[j]);
        }
        b.tip.position.copy(pts[n - 1]);
      } else {
        refPoint(a, k, b.group.position);
      }
      if (b.sphere) {
        refPoint(a, k, b.sphere.position);
        b.sphere.material.color.copy(c ? cueColor[c] : b.base);
        b.sphere.material.opacity = c === 2 ? 0.32 : c === 1 ? 0.22 : 0.12;
        b.sphere.visible = $("show-spheres").checked || c === 2;
      }
      b.path.geometry.setDrawRange(0, k + 1);
    }
    if (crowd) crowd.place(k);
    if (dist && pairArr && isFinite(pairArr[k])) {
      const pr = dist.pairs[pairArr[k]];
      const P = shapePairs ? shapePairs.points : null;
      if (P && isFinite(P[6 * k] + P[6 * k + 3])) {
        // the closest points of the team's closest shapes
        tmpA.set(P[6 * k], P[6 * k + 1], P[6 * k + 2]);
        tmpB.set(P[6 * k + 3], P[6 * k + 4], P[6 * k + 5]);
      } else {
        teamPoint(pr.a, k, tmpA);
        teamPoint(pr.b, k, tmpB);
      }
      const arr = pairGeom.attributes.position.array;
      arr.set([tmpA.x, tmpA.y, tmpA.z, tmpB.x, tmpB.y, tmpB.z]);
      pairGeom.attributes.position.needsUpdate = true;
      const lowCue = minArr[k] < dist.contact_m + dist.margin_m ? 2 : minArr[k] < dist.contact_m + dist.margin_m + dist.near_m ? 1 : 0;
      pairLine.material.color.set(lowCue ? cueColor[lowCue] : new T.Color(0x222222));
      pairLine.visible = true;
    } else {
      pairLine.visible = false;
    }
  }

  // --- cameras -----------------------------------------------------------------------------
  // each preset: a view direction; the distance is the smallest at which the focus box's eight
  // corners are all inside the view (found by bisection, 5 % margin)
  const presets = {
    free: new T.Vector3(0.75, -1.15, 0.75).normalize(),
    top: new T.Vector3(0, -1e-4, 1),
    side: new T.Vector3(0, -1, 0.02).normalize(),
  };
  const corners = [];
  for (const x of [flo[0], fhi[0]]) for (const y of [flo[1], fhi[1]]) for (const z of [flo[2], fhi[2]]) corners.push(new T.Vector3(x, y, z));
  function fitDistance(dir) {
    const vfov = (camera.fov * Math.PI) / 180, ty = Math.tan(vfov / 2) / 1.05, tx = ty * camera.aspect;
    const fits = (d) => {
      camera.position.copy(centre).addScaledVector(dir, d);
      camera.lookAt(centre);
      camera.updateMatrixWorld();
      const inv = camera.matrixWorldInverse;
      return corners.every((c) => {
        const p = c.clone().applyMatrix4(inv);
        return -p.z > 1e-6 && Math.abs(p.x) <= -p.z * tx && Math.abs(p.y) <= -p.z * ty;
      });
    };
    let a = 0, b = span * 0.5;
    while (!fits(b) && b < span * 1e4) { a = b; b *= 2; }
    for (let i = 0; i < 40; i++) { const m = (a + b) / 2; if (fits(m)) b = m; else a = m; }
    return b;
  }
  function setCamera(name) {
    const dir = presets[name];
    const d = fitDistance(dir); // moves the camera: before the placement below
    camera.position.copy(centre).addScaledVector(dir, d);
    controls.target.copy(centre);
    controls.update();
    for (const el of document.querySelectorAll("[data-camera]")) el.classList.toggle("on", el.dataset.camera === name);
    requestRender();
  }
  for (const el of document.querySelectorAll("[data-camera]")) el.addEventListener("click", () => setCamera(el.dataset.camera));
  controls.addEventListener("change", () => {
    for (const el of document.querySelectorAll("[data-camera]")) el.classList.toggle("on", false);
    requestRender();
  });

  // --- 2-D plots (SVG) ---------------------------------------------------------------------
  const M = { l: 46, r: 8, t: 6, b: 22 };
  function niceTicks(a, b, n) {
    if (!(b > a)) return [a];
    const raw = (b - a) / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const st = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
    const out = [];
    for (let v = Math.ceil(a / st) * st; v <= b + 1e-9 * st; v += st) out.push(Math.abs(v) < 1e-12 * st ? 0 : v);
    return out;
  }
  function el(name, attrs, parent) {
    const e = document.createElementNS(SVGNS, name);
    for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
    if (parent) parent.appendChild(e);
    return e;
  }
  function makePlot(svg, spec) {
    while (svg.firstChild) svg.removeChild(svg.firstChild);
    const W = svg.clientWidth || 380, H = svg.clientHeight || 190;
    svg.setAttribute("viewBox", `0 0 ${W} ${H}`);
    const t0 = t[0], t1 = t[F - 1] > t0 ? t[F - 1] : t0 + 1;
    let ylo = Infinity, yhi = -Infinity;
    for (const s of spec.series) for (const v of s.values) if (isFinite(v) && (!spec.log || v > 0)) { if (v < ylo) ylo = v; if (v > yhi) yhi = v; }
    for (const h of spec.hlines || []) if (isFinite(h.y) && (!spec.log || h.y > 0)) { ylo = Math.min(ylo, h.y); yhi = Math.max(yhi, h.y); }
    if (!isFinite(ylo)) { ylo = 0; yhi = 1; }
    if (spec.ymax !== undefined && spec.ymax < yhi) yhi = spec.ymax;
    let tr = (v) => v;
    if (spec.log) { tr = (v) => Math.log10(v); ylo = Math.log10(ylo); yhi = Math.log10(yhi); }
    if (yhi - ylo < 1e-12) { ylo -= 0.5; yhi += 0.5; }
    const padY = 0.05 * (yhi - ylo); ylo -= padY; yhi += padY;
    const X = (v) => M.l + ((v - t0) / (t1 - t0)) * (W - M.l - M.r);
    const Yp = (v) => M.t + (1 - (tr(v) - ylo) / (yhi - ylo)) * (H - M.t - M.b);
    const g = el("g", {}, svg);
    el("rect", { x: M.l, y: M.t, width: W - M.l - M.r, height: H - M.t - M.b, fill: "#fff", stroke: "#d9dce3" }, g);
    for (const band of spec.bands || []) el("rect", { x: X(t[band[0]]), y: M.t, width: Math.max(X(t[band[1]]) - X(t[band[0]]), 1), height: H - M.t - M.b, fill: band[2], opacity: 0.14 }, g);
    const yt = spec.log ? niceTicks(Math.ceil(ylo), Math.floor(yhi), 4).filter((v) => Number.isInteger(v)).map((v) => Math.pow(10, v)) : niceTicks(ylo, yhi, 4);
    for (const v of yt) {
      const y = Yp(v);
      if (y < M.t - 0.5 || y > H - M.b + 0.5) continue;
      el("line", { x1: M.l, x2: W - M.r, y1: y, y2: y, stroke: "#eef0f3" }, g);
      el("text", { x: M.l - 4, y: y + 3, "text-anchor": "end" }, g).textContent = spec.log ? `1e${Math.round(Math.log10(v))}` : Number(v.toPrecision(4)).toString();
    }
    for (const v of niceTicks(t0, t1, 5)) el("text", { x: X(v), y: H - 8, "text-anchor": "middle" }, g).textContent = Number(v.toPrecision(4)).toString();
    el("text", { x: W - M.r, y: H - 8 + 0, "text-anchor": "end" }, g).textContent = "";
    const yl = el("text", { x: 10, y: M.t + (H - M.t - M.b) / 2, "text-anchor": "middle", transform: `rotate(-90 10 ${M.t + (H - M.t - M.b) / 2})` }, g);
    yl.textContent = spec.ylabel || "";
    for (const h of spec.hlines || []) {
      if (!isFinite(h.y) || (spec.log && h.y <= 0)) continue;
      el("line", { x1: M.l, x2: W - M.r, y1: Yp(h.y), y2: Yp(h.y), stroke: h.color, "stroke-dasharray": h.dash || "4 3", "stroke-width": 1 }, g);
    }
    for (const s of spec.series) {
      let d = "", pen = false;
      for (let k = 0; k < F; k++) {
        const v = s.values[k];
        if (!isFinite(v) || (spec.log && v <= 0)) { pen = false; continue; }
        d += (pen ? "L" : "M") + X(t[k]).toFixed(1) + " " + Math.max(Yp(v), M.t - 2).toFixed(1);
        pen = true;
      }
      el("path", { d, fill: "none", stroke: s.color, "stroke-width": s.width || 1.2, opacity: s.opacity || 1, "stroke-dasharray": s.dash || "none" }, g);
    }
    const cursor = el("line", { class: "cursor", id: svg.id.replace("-plot", "-cursor"), x1: M.l, x2: M.l, y1: M.t, y2: H - M.b, stroke: "#111", "stroke-width": 1 }, g);
    const dot = spec.track ? el("circle", { r: 3, fill: spec.track.color, cx: -10, cy: -10 }, g) : null;
    svg.onclick = (ev) => {
      const r = svg.getBoundingClientRect();
      const tv = t0 + ((ev.clientX - r.left) * (W / r.width) - M.l) / (W - M.l - M.r) * (t1 - t0);
      setFrame(frameAt(tv));
    };
    return {
      move(k) {
        const x = X(t[k]).toFixed(1);
        cursor.setAttribute("x1", x);
        cursor.setAttribute("x2", x);
        if (dot) {
          const v = spec.track.values[k];
          const ok = isFinite(v) && (!spec.log || v > 0);
          dot.setAttribute("cx", ok ? x : -10);
          dot.setAttribute("cy", ok ? Math.max(Yp(v), M.t).toFixed(1) : -10);
        }
      },
    };
  }

  function bandsOf(flag) {
    const out = [];
    let start = -1;
    for (let k = 0; k <= F; k++) {
      const on = k < F && flag(k);
      if (on && start < 0) start = k;
      if (!on && start >= 0) { out.push([start, Math.min(k, F - 1), RED]); start = -1; }
    }
    return out;
  }

  let distPlot = null, chanPlot = null;
  function buildDistPlot() {
    const svg = $("dist-plot");
    if (!dist) {
      svg.style.display = "none";
      $("dist-title").textContent = "distances";
      $("dist-note").textContent = agents.length + (crowd ? crowd.M : 0) > 1 ? "No pair distance series in this run's record (big teams record none by default); the facts above give the closest approach." : "A single robot: no pair distance.";
      distPlot = null;
      return;
    }
    const hit = dist.contact_m + dist.margin_m;
    const series = [];
    const names = Object.keys(dist.curves);
    const closest = dist.closest ? dist.closest.pair : null;
    if (dist.pair_count <= names.length) {
      const pal = ["#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf"];
      names.forEach((n, i) => series.push({ values: decode(dist.curves[n]), color: n === closest && names.length > 1 ? "#000" : pal[i % pal.length], width: n === closest ? 2 : 1.2 }));
    } else {
      for (const a of agents) if (a.nearArr) series.push({ values: a.nearArr, color: "#b9bec8", width: 0.6, opacity: 0.8 });
      series.push({ values: minArr, color: "#000", width: 1.6 });
      if (closest) series.push({ values: decode(dist.curves[closest]), color: ORANGE, width: 1.2, dash: "5 3" });
    }
    const hl = [{ y: dist.contact_m, color: RED, dash: "5 3" }, { y: hit + dist.near_m, color: ORANGE, dash: "2 3" }];
    if (dist.margin_m > 0) hl.push({ y: hit, color: RED, dash: "2 2" });
    // a run that throws robots far away would flatten the interesting part: clip the axis at
    // 2.5 times the larger of the initial minimum and the near-miss line when the curves go 3 times beyond
    let top = -Infinity;
    for (const sr of series) for (const v of sr.values) if (isFinite(v) && v > top) top = v;
    const first = isFinite(minArr[0]) ? minArr[0] : 0;
    const cap = 2.5 * Math.max(first, hit + dist.near_m, 1e-3);
    const clipped = top > 1.2 * cap && top > 3 * Math.max(first, hit + dist.near_m);
    distPlot = makePlot(svg, { series, hlines: hl, ylabel: dist.kind === "centre" ? "centre d [m]" : "surface d [m]", bands: bandsOf((k) => minArr[k] < hit), track: { values: minArr, color: "#000" }, ymax: clipped ? cap : undefined });
    $("dist-title").textContent = `${dist.label}, closest pair highlighted`;
    let note = dist.pair_count <= names.length ? `pairs: ${names.map(esc).join(", ")}` : `black: minimum over ${dist.pair_count} pairs; orange dashed: the closest pair ${esc(closest || "")}; grey: each robot's nearest neighbour`;
    if (dist.closest) note += `. Closest approach ${fmt(dist.closest.value_m, 4)} m at t = ${fmt(dist.closest.t_s, 4)} s (${esc(dist.closest.pair)}).`;
    if (shapePairs && dist.closest && isFinite(shapePairs.which[dist.closest.frame])) note += ` Closest shapes there: ${esc(shapePairs.labels[shapePairs.which[dist.closest.frame]])}; the black segment joins the closest shapes.`;
    if (clipped) note += ` Axis clipped at ${fmt(cap, 3)} m (curves reach ${fmt(top, 3)} m).`;
    note += ` Red dashed: ${esc(dist.contact_label)}; orange dotted: near miss (${fmt(dist.near_m, 3)} m beyond)${dist.margin_m > 0 ? `; red dotted: safety margin ${fmt(dist.margin_m, 3)} m` : ""}; red bands: in collision.`;
    $("dist-note").innerHTML = note;
  }

  const chanSelect = $("channel");
  for (const c of doc.channels) {
    const o = document.createElement("option");
    o.value = c;
    o.textContent = c;
    chanSelect.appendChild(o);
  }
  const varies = (c) => agents.some((a) => { const v = a.chan[c]; if (!v) return false; let ref = NaN; for (const x of v) { if (!isFinite(x)) continue; if (isNaN(ref)) ref = x; else if (Math.abs(x - ref) > 1e-12 * Math.max(1, Math.abs(ref))) return true; } return false; });
  const preferred = ["apf.q", "cbf.h_min", "orca.speed"].find((c) => doc.channels.includes(c) && varies(c)) || doc.channels.find(varies) || doc.channels[0];
  if (preferred) chanSelect.value = preferred;
  function buildChanPlot() {
    const c = chanSelect.value;
    const svg = $("chan-plot");
    if (!c) {
      svg.style.display = "none";
      chanSelect.style.display = "none";
      $("chan-note").textContent = "No diagnostic channel was recorded.";
      chanPlot = null;
      return;
    }
    const series = agents.filter((a) => a.chan[c]).map((a) => ({ values: a.chan[c], color: a.color, width: agents.length > 8 ? 0.8 : 1.3 }));
    let lo2 = Infinity, hi2 = -Infinity, positive = true;
    for (const s of series) for (const v of s.values) if (isFinite(v)) { lo2 = Math.min(lo2, v); hi2 = Math.max(hi2, v); if (v <= 0) positive = false; }
    const log = positive && isFinite(lo2) && hi2 / lo2 > 50;
    const hl = c.startsWith("apf.") ? [{ y: 1, color: "#999", dash: "2 3" }] : [];
    chanPlot = makePlot(svg, { series, log, ylabel: c + (log ? " (log)" : ""), hlines: hl });
    const flat = !varies(c);
    $("chan-note").textContent = `${c} of each robot${doc.thinning ? ` drawn in full (${agents.length} of ${doc.thinning.agents})` : ""} (robot colours)` + (flat ? "; constant over the run" : "") + (c === "apf.q" ? "; 1 = no avoidance term" : "") + ".";
  }
  chanSelect.addEventListener("change", () => { buildChanPlot(); updateCursors(); });

  // legend
  if (agents.length <= 24 && !doc.thinning) {
    $("legend").innerHTML = agents.map((a) => `<span><span class="sw" style="background:${a.color}"></span>${esc(a.name)} <small>(${esc(a.model)})</small></span>`).join("");
  } else {
    $("legend").textContent = doc.thinning ? `${doc.thinning.agents} robots, coloured in scenario order; ${agents.length} drawn in full, ${crowd.M} as dots.` : `${agents.length} robots, coloured in scenario order.`;
  }

  // --- time --------------------------------------------------------------------------------
  const slider = $("slider");
  slider.max = String(F - 1);
  let frame = 0, playing = false, simTime = t[0], lastWall = 0, dirty = true;
  function frameAt(tv) {
    let a = 0, b = F - 1;
    if (tv <= t[0]) return 0;
    if (tv >= t[F - 1]) return F - 1;
    while (b - a > 1) { const m = (a + b) >> 1; if (t[m] <= tv) a = m; else b = m; }
    return a;
  }
  function updateCursors() {
    if (distPlot) distPlot.move(frame);
    if (chanPlot) chanPlot.move(frame);
  }
  function updateHud() {
    const k = frame;
    $("time").textContent = `t = ${t[k].toFixed(3)} s`;
    $("hud-time").textContent = `t = ${t[k].toFixed(3)} s / ${t[F - 1].toFixed(2)} s`;
    let worst = 0;
    for (const a of agents) worst = Math.max(worst, cue(a, k));
    const c = $("hud-cue");
    c.className = "cue " + (dist ? ["clear", "near", "collision"][worst] : "");
    c.textContent = dist ? ["clear", "near miss", "COLLISION"][worst] : "";
    if (dist && pairArr && isFinite(pairArr[k])) $("hud-closest").textContent = `closest ${dist.pairs[pairArr[k]].name}: ${dist.kind} distance ${fmt(minArr[k], 4)} m`;
    if (shapePairs && isFinite(shapePairs.which[k])) $("hud-closest").textContent = `closest shapes ${shapePairs.labels[shapePairs.which[k]]}: ${fmt(shapePairs.low[k], 4)} m`;
  }
  function setFrame(k) {
    frame = Math.max(0, Math.min(F - 1, k | 0));
    slider.value = String(frame);
    if (!playing) simTime = t[frame];
    placeBodies(frame);
    updateCursors();
    updateHud();
    requestRender();
  }
  slider.addEventListener("input", () => { pause(); setFrame(parseInt(slider.value, 10)); });
  const playBtn = $("play");
  function pause() { playing = false; playBtn.innerHTML = "&#9654; play"; }
  function play() {
    if (frame >= F - 1) setFrame(0);
    playing = true;
    simTime = t[frame];
    lastWall = performance.now();
    playBtn.innerHTML = "&#10073;&#10073; pause";
    requestRender();
  }
  playBtn.addEventListener("click", () => (playing ? pause() : play()));
  document.addEventListener("keydown", (ev) => {
    if (ev.target && ev.target.tagName === "SELECT") return;
    if (ev.code === "Space") { ev.preventDefault(); playing ? pause() : play(); }
    else if (ev.code === "ArrowRight") { pause(); setFrame(frame + 1); }
    else if (ev.code === "ArrowLeft") { pause(); setFrame(frame - 1); }
  });
  for (const id of ["show-spheres", "show-paths", "show-goals"]) $(id).addEventListener("change", () => {
    for (const p of paths) p.visible = $("show-paths").checked;
    for (const g of goals) g.visible = $("show-goals").checked;
    placeBodies(frame);
    requestRender();
  });

  let renders = 0;
  function requestRender() { dirty = true; }
  function resize() {
    const w = view.clientWidth, h = view.clientHeight;
    renderer.setSize(w, h, true);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
    buildDistPlot();
    buildChanPlot();
    updateCursors();
    dirty = true;
  }
  window.addEventListener("resize", resize);
  function loop(now) {
    if (playing) {
      const speed = parseFloat($("speed").value);
      simTime += ((now - lastWall) / 1000) * speed;
      lastWall = now;
      const k = frameAt(simTime);
      if (k !== frame) setFrame(k);
      if (k >= F - 1) pause();
    }
    if (dirty) {
      renderer.render(scene, camera);
      renders++;
      dirty = false;
    }
    requestAnimationFrame(loop);
  }

  resize();
  setCamera(doc.dim === 2 ? "top" : "free");
  setFrame(0);
  renderer.render(scene, camera);
  renders++;
  dirty = false;
  requestAnimationFrame(loop);
  window.sdreapfViewer = {
    ready: true,
    nFrames: F,
    get frame() { return frame; },
    get renders() { return renders; },
    // what each robot is drawn as (from its recorded drawing): for tests and the curious
    bodies: bodies.map((b) => ({ name: b.a.name, kind: b.a.kind, rotors: b.rotors || 0, links: b.links ? b.links.length : b.shapes ? b.shapes.length : 0 })),
    // a thinned page: the robots drawn as dots, and where crowd robot i is at frame k
    crowd: crowd ? crowd.M : 0,
    crowdAt: crowd ? (i, k) => crowd.at(i, k, new T.Vector3()).toArray() : null,
    setFrame,
    setCamera,
    camera,
    play,
    pause,
  };
  document.body.dataset.ready = "1";
})();
