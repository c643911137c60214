// Tandem's viewer: draws a workcell from POST /v1/scene (robots from their URDFs, obstacles,
// held parts, commanded paths, closest approaches) and plays a trajectory. Between samples
// the joints follow the quintic through each end's position, velocity and acceleration, as
// a ros2_control joint_trajectory_controller does. window.tandem exposes the page's state.
(function () {
  'use strict';
  const { THREE, OrbitControls, STLLoader, OBJLoader, ColladaLoader, URDFLoader } = window.TandemThree;

  const ARM_COLORS = [0x3f7fd0, 0xe08a2c];
  const KIND_COLORS = { obstacle: 0xd62728, arm: 0x9b30d9, self: 0x17becf };
  const $ = (id) => document.getElementById(id);

  const state = {
    ready: false, // a scene is drawn and every mesh of it loaded
    errors: [], // what went wrong, as shown in the status line
    time: 0,
    duration: 0,
    playing: false,
    speed: 1,
    joints: {}, // trajectory joint name -> the value applied at `time`
    tools: [], // each tool frame's world position as drawn (three.js's scene graph)
    robots: [], // per robot: name, meshes loaded, joint count
    segment: null,
    scene: null,
    trajectory: null,
    request: null,
  };
  window.tandem = state;

  // ---- renderer, camera, world ----
  const canvas = $('view');
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const world = new THREE.Scene();
  world.background = new THREE.Color(0xf4f5f7);
  const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
  camera.up.set(0, 0, 1); // z up, as robots are
  camera.position.set(2.2, -2.0, 1.6);
  const controls = new OrbitControls(camera, canvas);
  controls.target.set(0.5, 0, 0.3);
  controls.update();
  world.add(new THREE.HemisphereLight(0xffffff, 0x8899aa, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(2, -3, 4);
  world.add(sun);
  const grid = new THREE.GridHelper(4, 40, 0xb8bec8, 0xd8dce2);
  grid.rotation.x = Math.PI / 2;
  world.add(grid);
  world.add(new THREE.AxesHelper(0.2));
  let content = new THREE.Group();
  world.add(content);

  function resize() {
    const w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== Math.floor(w * renderer.getPixelRatio()) || canvas.height !== Math.floor(h * renderer.getPixelRatio())) {
      renderer.setSize(w, h, false);
      camera.aspect = w / Math.max(h, 1);
      camera.updateProjectionMatrix();
    }
  }

  // ---- small builders ----
  const material = (color, opacity = 1) => new THREE.MeshPhongMaterial({
    color, transparent: opacity < 1, opacity, depthWrite: opacity >= 1, shininess: 30,
  });
  const vec = (p) => new THREE.Vector3(p[0], p[1], p[2]);
  function poseMatrix(pose) {
    const q = pose.orientation, p = pose.position;
    return new THREE.Matrix4().compose(
      new THREE.Vector3(p.x, p.y, p.z), new THREE.Quaternion(q.x, q.y, q.z, q.w), new THREE.Vector3(1, 1, 1));
  }
  function setMatrix(object, matrix) {
    matrix.decompose(object.position, object.quaternion, object.scale);
  }
  function capsule(a, b, radius, mat) {
    const A = vec(a), B = vec(b), axis = B.clone().sub(A), length = axis.length();
    const mesh = new THREE.Mesh(new THREE.CapsuleGeometry(radius, length, 6, 16), mat);
    mesh.position.copy(A).add(B).multiplyScalar(0.5);
    if (length > 1e-12) mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), axis.normalize());
    return mesh;
  }
  function decode(url) { // a data: or served URL -> ArrayBuffer
    return fetch(url).then((r) => {
      if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
      return r.arrayBuffer();
    });
  }
  function meshObject(buffer, format, mat) {
    if (format === 'stl') {
      const geometry = new STLLoader().parse(buffer);
      geometry.computeVertexNormals(); // meshes whose facet normals are zero draw black
      return new THREE.Mesh(geometry, mat);
    }
    const text = new TextDecoder().decode(buffer);
    if (format === 'obj') {
      const group = new OBJLoader().parse(text);
      group.traverse((c) => { if (c.isMesh) c.material = mat; });
      return group;
    }
    return new ColladaLoader().parse(text, '').scene;
  }
  // A shape of the request (an obstacle, or a held part in the tool frame).
  function shape(s, mat, pending) {
    if (s.type === 'sphere') {
      const m = new THREE.Mesh(new THREE.SphereGeometry(s.radius, 32, 16), mat);
      m.position.copy(vec([s.center.x, s.center.y, s.center.z]));
      return m;
    }
    if (s.type === 'capsule') return capsule([s.a.x, s.a.y, s.a.z], [s.b.x, s.b.y, s.b.z], s.radius, mat);
    const holder = new THREE.Group();
    setMatrix(holder, poseMatrix(s.pose));
    if (s.type === 'box') {
      holder.add(new THREE.Mesh(new THREE.BoxGeometry(s.size.x, s.size.y, s.size.z), mat));
    } else if (s.type === 'cylinder') {
      const c = new THREE.Mesh(new THREE.CylinderGeometry(s.radius, s.radius, s.length, 32), mat);
      c.rotation.x = Math.PI / 2; // three's cylinders are along y; the request's along z
      holder.add(c);
    } else if (s.type === 'mesh') {
      pending.push(decode('data:application/octet-stream;base64,' + s.data)
        .then((buffer) => holder.add(meshObject(buffer, s.format, mat))));
    }
    return holder;
  }
  function polyline(points, color, width = 1) {
    const geometry = new THREE.BufferGeometry().setFromPoints(points.map(vec));
    return new THREE.Line(geometry, new THREE.LineBasicMaterial({ color, linewidth: width }));
  }
  function frames(positions, axes, size) { // a small x/y/z triad at every given pose
    const vertices = [], colors = [];
    const rgb = [[0.85, 0.1, 0.1], [0.1, 0.65, 0.1], [0.1, 0.3, 0.9]];
    const stride = Math.max(1, Math.round((positions.length - 1) / Math.max(axes.length - 1, 1)));
    axes.forEach((frame, k) => {
      const origin = positions[Math.min(k * stride, positions.length - 1)];
      frame.forEach((axis, i) => {
        vertices.push(...origin, origin[0] + size * axis[0], origin[1] + size * axis[1], origin[2] + size * axis[2]);
        colors.push(...rgb[i], ...rgb[i]);
      });
    });
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.Float32BufferAttribute(vertices, 3));
    geometry.setAttribute('color', new THREE.Float32BufferAttribute(colors, 3));
    return new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ vertexColors: true }));
  }

  // ---- robots ----
  function loadRobot(spec, index, pending) {
    const color = ARM_COLORS[index % 2];
    const loader = new URDFLoader();
    loader.parseVisual = false; // draw what the planner checks: the collision model
    loader.parseCollision = spec.geometry === 'urdf';
    loader.packages = (pkg) => 'package://' + pkg; // keep URIs as written; spec.meshes maps them
    const entry = { name: spec.name, meshes: 0, joints: spec.joints.length, object: null };
    loader.loadMeshCb = (path, manager, mat, done) => {
      const mesh = spec.meshes[path];
      if (!mesh) { done(null, new Error(`no mesh for ${path}`)); return; }
      pending.push(decode(mesh.url).then((buffer) => {
        done(meshObject(buffer, mesh.format, material(color)));
        entry.meshes += 1;
      }, (error) => done(null, error)));
    };
    const urdf = loader.parse(spec.urdf);
    urdf.traverse((c) => { if (c.isURDFCollider) c.visible = true; });
    for (const cap of spec.capsules) {
      const link = urdf.links[cap.link];
      if (!link) throw new Error(`${spec.name}: no link ${cap.link} in its URDF`);
      link.add(capsule(cap.a, cap.b, cap.radius, material(color, 0.9)));
      entry.meshes += 1;
    }
    // base_link at the robot's base: the root moved by base * (root -> base_link)^-1
    urdf.updateMatrixWorld(true);
    const base = urdf.links[spec.base_link];
    if (!base) throw new Error(`${spec.name}: no link ${spec.base_link} in its URDF`);
    const rootToBase = urdf.matrixWorld.clone().invert().multiply(base.matrixWorld);
    const holder = new THREE.Group();
    setMatrix(holder, poseMatrix(spec.base).multiply(rootToBase.invert()));
    holder.add(urdf);
    entry.object = holder;
    const joints = spec.joints.map((j) => {
      const joint = urdf.joints[j.urdf_joint];
      if (!joint) throw new Error(`${spec.name}: no joint ${j.urdf_joint} in its URDF`);
      joint.ignoreLimits = true; // show the trajectory as it is, past a limit too (pinv)
      return { name: j.name, index: j.index, joint };
    });
    const tools = spec.tools.map((tool) => {
      const tip = urdf.frames[tool.tip_link];
      if (!tip) throw new Error(`${spec.name}: no link ${tool.tip_link} in its URDF`);
      const frame = new THREE.Group();
      setMatrix(frame, poseMatrix(tool.pose));
      frame.add(new THREE.AxesHelper(0.06));
      const partMaterial = material(0x7c8a99, 0.95);
      tool.parts.forEach((part) => frame.add(shape(part, partMaterial, pending)));
      tip.add(frame);
      return { arm: tool.arm, name: tool.name, frame };
    });
    return { entry, joints, tools, urdf };
  }

  // ---- trajectory sampling ----
  // Position at t on sample k's interval: the quintic Hermite through both ends' position,
  // velocity and acceleration (cubic without accelerations, straight without velocities).
  function interpolate(points, t) {
    const n = points.length;
    if (t <= points[0].time_from_start || n === 1) return points[0].positions.slice();
    if (t >= points[n - 1].time_from_start) return points[n - 1].positions.slice();
    let lo = 0, hi = n - 1;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (points[mid].time_from_start <= t) lo = mid; else hi = mid;
    }
    const a = points[lo], b = points[hi];
    const h = b.time_from_start - a.time_from_start;
    if (h <= 0) return b.positions.slice();
    const s = (t - a.time_from_start) / h, s2 = s * s, s3 = s2 * s, s4 = s3 * s, s5 = s4 * s;
    const hasV = a.velocities && a.velocities.length && b.velocities && b.velocities.length;
    const hasA = hasV && a.accelerations && a.accelerations.length && b.accelerations && b.accelerations.length;
    return a.positions.map((p0, j) => {
      const p1 = b.positions[j];
      if (!hasV) return p0 + s * (p1 - p0);
      const v0 = a.velocities[j] * h, v1 = b.velocities[j] * h;
      if (!hasA) {
        return (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * v0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * v1;
      }
      const a0 = a.accelerations[j] * h * h, a1 = b.accelerations[j] * h * h;
      return (1 - 10 * s3 + 15 * s4 - 6 * s5) * p0 + (s - 6 * s3 + 8 * s4 - 3 * s5) * v0
        + (0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5) * a0 + (0.5 * s3 - s4 + 0.5 * s5) * a1
        + (-4 * s3 + 7 * s4 - 3 * s5) * v1 + (10 * s3 - 15 * s4 + 6 * s5) * p1;
    });
  }

  // ---- the shown scene ----
  let drawn = null; // { robots: [loadRobot()], tools: [by arm], limitRows }

  function clearContent() {
    world.remove(content);
    content.traverse((c) => {
      if (c.geometry) c.geometry.dispose();
      if (c.material) (Array.isArray(c.material) ? c.material : [c.material]).forEach((m) => m.dispose());
    });
    content = new THREE.Group();
    world.add(content);
  }

  async function show(request, trajectory, scene) {
    state.ready = false;
    clearContent();
    const pending = [];
    const robots = scene.robots.map((spec, k) => loadRobot(spec, k, pending));
    robots.forEach((r) => content.add(r.entry.object));
    const tools = [];
    robots.forEach((r) => r.tools.forEach((t) => { tools[t.arm] = t; }));
    const obstacleMaterial = material(0xc9a0a0, 0.55);
    scene.obstacles.forEach((o) => content.add(shape(o, obstacleMaterial, pending)));
    // The commanded paths: tool 2's relative path rides in tool 1's frame.
    for (const path of scene.commanded) {
      const group = new THREE.Group();
      group.add(polyline(path.positions, 0x2a9d4b, 2));
      group.add(frames(path.positions, path.axes, 0.015));
      (path.frame === 'tool1' ? tools[0].frame : content).add(group);
    }
    scene.tool_paths.forEach((positions, arm) => {
      if (positions.length > 1) content.add(polyline(positions, ARM_COLORS[arm], 1));
    });
    for (const mark of scene.closest) {
      const color = KIND_COLORS[mark.kind];
      const markMaterial = new THREE.MeshBasicMaterial({ color });
      content.add(polyline(mark.points, color, 2));
      mark.points.forEach((p) => {
        const dot = new THREE.Mesh(new THREE.SphereGeometry(0.008, 12, 8), markMaterial);
        dot.position.copy(vec(p));
        content.add(dot);
      });
    }
    drawn = { robots, tools, scene, request, trajectory };
    state.scene = scene;
    state.request = request;
    state.trajectory = trajectory;
    state.robots = robots.map((r) => r.entry);
    state.duration = trajectory ? trajectory.points[trajectory.points.length - 1].time_from_start : 0;
    writePanels();
    await Promise.all(pending);
    seek(0);
    frameCamera();
    state.ready = true;
    return state;
  }

  function frameCamera() {
    const box = new THREE.Box3();
    content.updateMatrixWorld(true);
    content.traverse((c) => { if (c.isMesh) box.expandByObject(c); });
    if (box.isEmpty()) return;
    const center = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3()).length();
    const distance = Math.max(size, 0.5) / (2 * Math.tan((camera.fov * Math.PI) / 360)) * 1.05;
    controls.target.copy(center);
    camera.position.copy(center).add(new THREE.Vector3(0.45, -0.75, 0.5).normalize().multiplyScalar(distance));
    controls.update();
  }

  function applyJoints(q) {
    state.joints = {};
    for (const robot of drawn.robots) {
      for (const j of robot.joints) {
        j.joint.setJointValue(q[j.index]);
        state.joints[j.name] = j.joint.jointValue[0]; // what the model now holds
      }
    }
    content.updateMatrixWorld(true);
    const p = new THREE.Vector3();
    state.tools = drawn.tools.map((t) => t.frame.getWorldPosition(p).toArray());
  }

  function seek(t) {
    if (!drawn) return;
    const trajectory = drawn.trajectory;
    state.time = Math.min(Math.max(t, 0), state.duration);
    applyJoints(trajectory ? interpolate(trajectory.points, state.time) : drawn.scene.start);
    state.segment = currentSegment();
    writeTimeline();
    updateLimitRows();
  }

  function currentSegment() {
    const trajectory = drawn.trajectory;
    if (!trajectory || !trajectory.segments) return null;
    const points = trajectory.points;
    let found = null;
    trajectory.segments.forEach((s, index) => {
      if (points[s.start_index].time_from_start <= state.time + 1e-12) found = { index, task: s.task, type: s.type };
    });
    return found;
  }

  // ---- panels ----
  const fmt = (v, digits = 3) => (v === null || v === undefined ? '–' : Number(v).toFixed(digits));
  function writeTimeline() {
    $('clock').textContent = `t = ${fmt(state.time)} / ${fmt(state.duration)} s`;
    const s = state.segment;
    $('segment').textContent = s ? `segment ${s.index}: ${s.type}${s.task >= 0 ? ` (task ${s.task})` : ''}` : '';
    if (!scrubbing) $('scrub').value = state.duration > 0 ? Math.round(1000 * state.time / state.duration) : 0;
  }
  function seekLink(time, text) {
    return `<a class="seek" data-time="${time}">${text}</a>`;
  }
  function writePanels() {
    const { scene, trajectory } = drawn;
    let summary = '';
    if (trajectory) {
      const m = trajectory.metrics || {};
      summary = `<h2>Trajectory</h2><table>
        <tr><td>status</td><td class="num">${trajectory.status || '–'} (${trajectory.mode || '–'})</td></tr>
        <tr><td>duration</td><td class="num">${fmt(state.duration)} s</td></tr>
        <tr><td>points</td><td class="num">${trajectory.points.length}</td></tr>
        <tr><td>max path deviation</td><td class="num">${m.max_path_deviation ? fmt(m.max_path_deviation.position * 1000, 4) + ' mm' : '–'}</td></tr>
        <tr><td>joint-limit excess</td><td class="num">${fmt(m.max_joint_limit_violation, 4)}</td></tr></table>`;
      if (trajectory.reason) summary += `<p>${escapeHtml(trajectory.reason)}</p>`;
    }
    $('summary').innerHTML = summary;
    const marks = scene.closest.map((c) => `<tr><td>${c.kind}</td><td class="num">${fmt(c.distance * 100, 2)} cm</td>
      <td>${seekLink(c.time, 't = ' + fmt(c.time, 2) + ' s')}<br>${escapeHtml(c.between[0])} – ${escapeHtml(c.between[1])}</td></tr>`);
    const limits = scene.limit_marks.map((l) => `<tr class="near"><td>${escapeHtml(l.joint)}</td>
      <td class="num">${fmt(l.margin, 4)} from ${l.side}</td><td>${seekLink(l.time, 't = ' + fmt(l.time, 2) + ' s')}</td></tr>`);
    $('marks').innerHTML = (marks.length ? `<h2>Closest approach</h2><table>${marks.join('')}</table>` : '')
      + (limits.length ? `<h2>Near a joint limit (within ${scene.near_limit * 100}% of its range)</h2><table>${limits.join('')}</table>` : '');
    const rows = scene.joint_names.map((name, j) => `<tr id="joint-${j}"><td>${escapeHtml(name)}</td>
      <td class="num" data-value></td><td><div class="bar">${limitBands(j)}<i></i></div></td></tr>`);
    $('limits').innerHTML = `<h2>Joints</h2><table>${rows.join('')}</table>`;
    $('legend').innerHTML = scene.robots.flatMap((r, k) => (r.tools.length > 1 ? r.tools : [{ name: r.name, arm: k }])
      .map((t) => `<span style="background:#${ARM_COLORS[t.arm % 2].toString(16)}"></span>${escapeHtml(t.name)}`)).join('')
      + '<span style="background:#2a9d4b"></span>commanded';
  }
  function limitBands(j) {
    const lo = drawn.scene.lower[j], hi = drawn.scene.upper[j];
    if (lo === null || hi === null) return '';
    const band = 100 * drawn.scene.near_limit;
    return `<b style="left:0;width:${band}%"></b><b style="right:0;width:${band}%"></b>`;
  }
  function updateLimitRows() {
    const scene = drawn.scene;
    scene.joint_names.forEach((name, j) => {
      const row = $('joint-' + j);
      if (!row) return;
      const q = state.joints[name], lo = scene.lower[j], hi = scene.upper[j];
      row.querySelector('[data-value]').textContent = fmt(q);
      if (lo === null || hi === null) { row.classList.remove('near'); return; }
      const share = (q - lo) / (hi - lo);
      row.querySelector('i').style.left = `calc(${Math.min(Math.max(share, 0), 1) * 100}% - 1px)`;
      row.classList.toggle('near', share < scene.near_limit || share > 1 - scene.near_limit);
    });
  }
  function escapeHtml(text) {
    return String(text).replace(/[&<>"]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' }[c]));
  }
  function setStatus(text, kind = '') {
    $('status').textContent = text;
    $('status').className = kind;
    if (kind === 'error') state.errors.push(text);
  }

  // ---- the service ----
  function headers() {
    const h = { 'content-type': 'application/json' };
    const key = $('key').value.trim();
    if (key) h.authorization = 'Bearer ' + key;
    return h;
  }
  async function call(path, body) {
    const response = await fetch(path, body === undefined ? { headers: headers() } : { method: 'POST', headers: headers(), body: JSON.stringify(body) });
    const payload = await response.json().catch(() => null);
    if (!response.ok) {
      const detail = payload && (payload.detail || payload.title);
      const fields = payload && payload.errors ? '\n' + payload.errors.map((e) => `${(e.loc || []).join(".")}: ${e.msg}`).join('\n') : '';
      throw new Error(`${path}: ${response.status} ${detail || ''}${fields}`);
    }
    return payload;
  }
  function parsed(id, what) {
    const text = $(id).value.trim();
    if (!text) return null;
    try { return JSON.parse(text); } catch (error) { throw new Error(`${what} is not JSON: ${error.message}`); }
  }
  async function showFromService(request, trajectory) {
    setStatus('Building the scene…');
    const scene = await call('v1/scene', { request, trajectory });
    await show(request, trajectory, scene);
    const status = trajectory ? `${trajectory.status || 'trajectory'}: ${trajectory.points.length} points, ${fmt(state.duration, 2)} s` : 'The workcell at its start (no trajectory).';
    setStatus(status + (trajectory && trajectory.reason ? `\n${trajectory.reason}` : ''), trajectory && trajectory.status === 'failed' ? 'failed' : '');
  }
  async function planAndShow() {
    const request = parsed('request', 'The request');
    if (!request) throw new Error('Paste or open a plan request first.');
    const mode = $('mode').value;
    if (mode) request.mode = mode;
    setStatus('Planning…');
    const trajectory = await call('v1/plan', request);
    $('trajectory').value = JSON.stringify(trajectory);
    await showFromService(request, trajectory);
  }
  async function showPasted() {
    const request = parsed('request', 'The request');
    if (!request) throw new Error('Paste or open a plan request first.');
    await showFromService(request, parsed('trajectory', 'The trajectory'));
  }
  async function showJob(id) {
    setStatus(`Loading job ${id}…`);
    const job = await call('v1/jobs/' + encodeURIComponent(id) + '?request=true');
    if (!job.result) throw new Error(`job ${id} is ${job.status}: no trajectory yet`);
    const request = job.request || parsed('request', 'The request');
    if (!request) throw new Error(`job ${id} carries no request: paste it to draw the workcell`);
    $('request').value = JSON.stringify(request, null, 1);
    $('trajectory').value = JSON.stringify(job.result);
    await showFromService(request, job.result);
  }
  const guarded = (action) => () => action().catch((error) => setStatus(error.message, 'error'));
  $('plan').addEventListener('click', guarded(planAndShow));
  $('show').addEventListener('click', guarded(showPasted));
  for (const [input, target] of [['request-file', 'request'], ['trajectory-file', 'trajectory']]) {
    $(input).addEventListener('change', async (event) => {
      const file = event.target.files[0];
      if (file) $(target).value = await file.text();
    });
  }

  // ---- timeline ----
  let scrubbing = false, last = null;
  $('play').addEventListener('click', () => setPlaying(!state.playing));
  $('speed').addEventListener('change', (e) => { state.speed = Number(e.target.value); });
  $('scrub').addEventListener('input', (e) => { scrubbing = true; setPlaying(false); seek(state.duration * e.target.value / 1000); scrubbing = false; });
  document.addEventListener('click', (e) => {
    const link = e.target.closest && e.target.closest('a.seek');
    if (link) { setPlaying(false); seek(Number(link.dataset.time)); }
  });
  document.addEventListener('keydown', (e) => {
    if (e.code === 'Space' && e.target.tagName !== 'TEXTAREA' && e.target.tagName !== 'INPUT') { e.preventDefault(); setPlaying(!state.playing); }
  });
  function setPlaying(on) {
    if (on && state.time >= state.duration) seek(0);
    state.playing = on && state.duration > 0;
    $('play').innerHTML = state.playing ? '&#10074;&#10074;' : '&#9654;';
  }
  function tick(now) {
    resize();
    if (state.playing && last !== null) {
      seek(state.time + state.speed * (now - last) / 1000);
      if (state.time >= state.duration) setPlaying(false);
    }
    last = now;
    renderer.render(world, camera);
    requestAnimationFrame(tick);
  }
  requestAnimationFrame(tick);

  // For tests and scripts: how many canvas pixels each robot covers, drawn alone in white.
  state.drawnPixels = function () {
    resize();
    const target = new THREE.WebGLRenderTarget(canvas.width, canvas.height);
    const white = new THREE.MeshBasicMaterial({ color: 0xffffff });
    const background = world.background, override = world.overrideMaterial;
    const hidden = [grid, ...world.children.filter((c) => c.isAxesHelper)];
    world.background = new THREE.Color(0x000000);
    world.overrideMaterial = white;
    hidden.forEach((c) => { c.visible = false; });
    const counts = drawn.robots.map((robot) => {
      const shown = content.children.map((c) => c.visible);
      content.children.forEach((c) => { c.visible = c === robot.entry.object; });
      renderer.setRenderTarget(target);
      renderer.render(world, camera);
      const pixels = new Uint8Array(4 * target.width * target.height);
      renderer.readRenderTargetPixels(target, 0, 0, target.width, target.height, pixels);
      content.children.forEach((c, k) => { c.visible = shown[k]; });
      let count = 0;
      for (let i = 0; i < pixels.length; i += 4) if (pixels[i] > 128) count += 1;
      return count;
    });
    renderer.setRenderTarget(null);
    world.background = background;
    world.overrideMaterial = override;
    hidden.forEach((c) => { c.visible = true; });
    target.dispose();
    white.dispose();
    return counts;
  };
  state.seek = (t) => { setPlaying(false); seek(t); renderer.render(world, camera); return state; };
  state.show = show;
  state.showFromService = showFromService;
  state.interpolate = interpolate;

  // An embedded page (tandem-plan --html) carries its scene; /viewer?job=<id> loads a job,
  // /viewer#request=<request> plans one.
  const embedded = window.TANDEM_EMBEDDED;
  if (embedded) {
    $('request').value = JSON.stringify(embedded.request, null, 1);
    $('trajectory').value = embedded.trajectory ? JSON.stringify(embedded.trajectory) : '';
    $('input').open = false;
    show(embedded.request, embedded.trajectory, embedded.scene)
      .then(() => setStatus(`${embedded.trajectory ? embedded.trajectory.status + ': ' : ''}${fmt(state.duration, 2)} s (embedded)`))
      .catch((error) => setStatus(error.message, 'error'));
  } else {
    const job = new URLSearchParams(window.location.search).get('job');
    // A sweep's map page links each variant as /viewer#request=<its request, URI-encoded>.
    const linked = new URLSearchParams(window.location.hash.slice(1)).get('request');
    if (job) guarded(() => showJob(job))();
    else if (linked) {
      $('request').value = linked;
      $('mode').value = '';
      guarded(planAndShow)();
    }
  }
})();
