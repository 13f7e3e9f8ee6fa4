// The motion page: plays the motions embedded in the page (#sb-data, written by `render html`)
// in lock-step with three.js, side by side or overlaid, with a timeline per motion below the
// view: mean joint acceleration, foot contacts and the keyframes a transfer pinned.
//
// Everything the page shows comes from the embedded data; nothing is fetched, so the page works
// from file://. The data's layout is described in examples/viewer/motion_page.h.
import {
  BufferGeometry,
  Color,
  CylinderGeometry,
  DirectionalLight,
  Float32BufferAttribute,
  Fog,
  HemisphereLight,
  InstancedMesh,
  LineBasicMaterial,
  LineSegments,
  Matrix4,
  MeshStandardMaterial,
  PerspectiveCamera,
  Quaternion,
  Scene,
  SphereGeometry,
  Vector3,
  WebGLRenderer,
} from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const kColors = ['#4e79a7', '#e15759', '#59a14f', '#f28e2b', '#b07aa1', '#76b7b2', '#edc948'];
const kSpacing = 1.4; // metres between neighbouring skeletons, side by side
const kJointRadius = 0.028; // metres
const kBoneRadius = 0.018; // metres
const kSvg = 'http://www.w3.org/2000/svg';

// ---- data --------------------------------------------------------------------------------------

function bytesOf(base64) {
  const text = atob(base64);
  const bytes = new Uint8Array(text.length);
  for (let i = 0; i < text.length; ++i) bytes[i] = text.charCodeAt(i);
  return new DataView(bytes.buffer);
}

// World joint positions [T][J] as Vector3: root (float32) plus body offsets from the root
// (int16 times body_scale), both little-endian, frame-major.
function decodePositions(m) {
  const root = bytesOf(m.root);
  const body = bytesOf(m.body);
  const joints = m.joints.length;
  const frames = [];
  for (let t = 0; t < m.frames; ++t) {
    const r = new Vector3(
      root.getFloat32((t * 3) * 4, true),
      root.getFloat32((t * 3 + 1) * 4, true),
      root.getFloat32((t * 3 + 2) * 4, true),
    );
    const pose = [r];
    for (let j = 1; j < joints; ++j) {
      const i = (t * (joints - 1) + (j - 1)) * 3;
      pose.push(new Vector3(
        r.x + body.getInt16(i * 2, true) * m.body_scale,
        r.y + body.getInt16((i + 1) * 2, true) * m.body_scale,
        r.z + body.getInt16((i + 2) * 2, true) * m.body_scale,
      ));
    }
    frames.push(pose);
  }
  return frames;
}

// ---- the 3D view -------------------------------------------------------------------------------

// One motion's figure: a sphere per joint and a cylinder per bone, as two instanced meshes.
class Figure {
  constructor(scene, motion, color) {
    this.motion = motion;
    this.poses = decodePositions(motion);
    this.offset = new Vector3();
    this.shownFrame = 0;
    const material = new MeshStandardMaterial({ color, roughness: 0.55, metalness: 0.05 });
    const joints = motion.joints.length;
    this.joints = new InstancedMesh(new SphereGeometry(kJointRadius, 12, 8), material, joints);
    this.bones = new InstancedMesh(new CylinderGeometry(1, 1, 1, 8), material, Math.max(joints - 1, 1));
    this.bones.count = Math.max(joints - 1, 0);
    for (const mesh of [this.joints, this.bones]) {
      mesh.frustumCulled = false; // the figure walks away from its bounding sphere
      scene.add(mesh);
    }
    this.up = new Vector3(0, 1, 0);
  }

  frames() { return this.poses.length; }

  show(frame) {
    const t = Math.min(Math.max(frame, 0), this.frames() - 1);
    this.shownFrame = t;
    const pose = this.poses[t];
    const m = new Matrix4();
    const q = new Quaternion();
    const p = new Vector3();
    const s = new Vector3();
    const d = new Vector3();
    pose.forEach((joint, j) => {
      m.makeTranslation(joint.x + this.offset.x, joint.y + this.offset.y, joint.z + this.offset.z);
      this.joints.setMatrixAt(j, m);
    });
    const parents = this.motion.parents;
    for (let j = 1; j < pose.length; ++j) {
      const a = pose[parents[j]];
      const b = pose[j];
      d.subVectors(b, a);
      const length = d.length();
      p.addVectors(a, b).multiplyScalar(0.5).add(this.offset);
      if (length > 1e-6) q.setFromUnitVectors(this.up, d.divideScalar(length));
      s.set(kBoneRadius, length, kBoneRadius);
      m.compose(p, q, s);
      this.bones.setMatrixAt(j - 1, m);
    }
    this.joints.instanceMatrix.needsUpdate = true;
    this.bones.instanceMatrix.needsUpdate = true;
  }

  // Where joint j is drawn now (read back from the instanced mesh).
  drawnJoint(j) {
    const m = new Matrix4();
    this.joints.getMatrixAt(j, m);
    return new Vector3().setFromMatrixPosition(m);
  }

  root() { return this.poses[this.shownFrame][0].clone().add(this.offset); }

  top() {
    let best = this.poses[this.shownFrame][0];
    for (const joint of this.poses[this.shownFrame]) if (joint.y > best.y) best = joint;
    return best.clone().add(this.offset);
  }
}

// The horizontal direction the first motion travels overall, and the one to its right.
function travelAxes(figure) {
  const first = figure.poses[0][0];
  const last = figure.poses[figure.frames() - 1][0];
  const along = new Vector3(last.x - first.x, 0, last.z - first.z);
  if (along.length() < 0.2) along.set(1, 0, 0);
  along.normalize();
  const across = new Vector3(-along.z, 0, along.x);
  return { along, across };
}

// A square ground grid of `cells` x `cells` one-metre cells, centred on the origin, made of
// one-cell segments: a long line with an end behind the camera is dropped whole by some
// software renderers (SwiftShader), so the grid near the camera would vanish.
function groundGrid(cells) {
  const points = [];
  const half = cells / 2;
  for (let i = -half; i <= half; ++i) {
    for (let k = -half; k < half; ++k) {
      points.push(i, 0, k, i, 0, k + 1, k, 0, i, k + 1, 0, i);
    }
  }
  const geometry = new BufferGeometry();
  geometry.setAttribute('position', new Float32BufferAttribute(points, 3));
  return new LineSegments(geometry, new LineBasicMaterial({ color: '#c9cdd4' }));
}

// ---- timeline ----------------------------------------------------------------------------------

function svgElement(name, attributes) {
  const element = document.createElementNS(kSvg, name);
  for (const [key, value] of Object.entries(attributes)) element.setAttribute(key, value);
  return element;
}

// One lane per motion: the acceleration curve, its foot contacts and its keyframes, with the
// current frame as a vertical line. x is in frames of the page, y in 0..100.
function buildLane(motion, index, span, accelerationMax, onPick) {
  const lane = document.createElement('div');
  lane.className = 'lane';
  lane.dataset.motion = String(index);
  const label = document.createElement('div');
  label.className = 'lane-label';
  const swatch = document.createElement('span');
  swatch.className = 'swatch';
  swatch.style.background = kColors[index % kColors.length];
  const name = document.createElement('span');
  name.textContent = motion.label;
  name.title = motion.file;
  const detail = document.createElement('small');
  const keys = motion.keyframes ? `, ${motion.keyframes.length} keyframes` : '';
  detail.textContent = `${motion.frames} frames${keys}`;
  label.append(swatch, name, document.createElement('br'), detail);

  const svg = svgElement('svg', {
    class: 'track', viewBox: `0 0 ${span} 100`, preserveAspectRatio: 'none',
  });
  svg.append(svgElement('rect', { class: 'track-bg', x: 0, y: 0, width: span, height: 100 }));
  // Foot contacts: a thin band per contact joint at the bottom (left joints first).
  const contacts = motion.contacts || [];
  contacts.forEach((contact, k) => {
    const y = 100 - (contacts.length - k) * 7;
    const side = contact.side || 'unknown';
    for (const [begin, end] of contact.runs) {
      const rect = svgElement('rect', {
        class: `contact contact-${side}`, x: begin, y, width: Math.max(end - begin, 0.5), height: 6,
      });
      rect.append(svgElement('title', {}));
      rect.firstChild.textContent = `${contact.joint} on the ground, frames ${begin}-${end - 1}`;
      svg.append(rect);
    }
  });
  // Mean joint acceleration, on the scale shared by every lane.
  const bottom = 100 - contacts.length * 7 - 4;
  const points = [];
  motion.acceleration.forEach((value, t) => {
    if (value === null) return;
    points.push(`${t},${(bottom - (value / accelerationMax) * (bottom - 6)).toFixed(2)}`);
  });
  if (points.length > 1) {
    svg.append(svgElement('polyline', { class: 'acceleration', points: points.join(' ') }));
  }
  // Keyframes: a mark per pinned frame; a click goes there.
  for (const frame of motion.keyframes || []) {
    const mark = svgElement('line', {
      class: 'keyframe', x1: frame, x2: frame, y1: 0, y2: 100, 'data-frame': frame,
    });
    mark.append(svgElement('title', {}));
    mark.firstChild.textContent = `keyframe at frame ${frame}`;
    mark.addEventListener('click', () => onPick(frame));
    svg.append(mark);
  }
  const cursor = svgElement('line', { class: 'cursor', x1: 0, x2: 0, y1: 0, y2: 100 });
  svg.append(cursor);
  svg.addEventListener('click', (event) => {
    if (event.target.classList.contains('keyframe')) return;
    const box = svg.getBoundingClientRect();
    onPick(Math.round(((event.clientX - box.left) / box.width) * span));
  });
  lane.append(label, svg);
  return { lane, cursor };
}

// ---- the page ----------------------------------------------------------------------------------

// True when WebGL runs on the CPU (SwiftShader, llvmpipe: headless browsers, virtual machines),
// where multisampling costs more than it is worth: measured in headless Chromium here, 8 frames/s
// with it and 14 without (docs/viewer.md).
function softwareRendering() {
  const gl = document.createElement('canvas').getContext('webgl2');
  const info = gl && gl.getExtension('WEBGL_debug_renderer_info');
  const name = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)) : '';
  gl?.getExtension('WEBGL_lose_context')?.loseContext();
  return /swiftshader|llvmpipe|softpipe|software/i.test(name);
}

function main() {
  const data = JSON.parse(document.getElementById('sb-data').textContent);
  const stage = document.getElementById('stage');
  const canvas = document.getElementById('view');
  const renderer = new WebGLRenderer({ canvas, antialias: !softwareRendering() });
  renderer.setPixelRatio(window.devicePixelRatio);
  const scene = new Scene();
  scene.background = new Color('#f4f5f7');
  scene.fog = new Fog('#f4f5f7', 10, 30);
  scene.add(new HemisphereLight('#ffffff', '#8a8f99', 2.2));
  const sun = new DirectionalLight('#ffffff', 1.6);
  sun.position.set(3, 6, 4);
  scene.add(sun);

  const figures = data.motions.map((m, i) => new Figure(scene, m, kColors[i % kColors.length]));
  const frames = Math.max(...figures.map((f) => f.frames()));
  const last = frames - 1;
  const { along, across } = travelAxes(figures[0]);

  let floor = Infinity;
  for (const f of figures) for (const pose of f.poses) for (const p of pose) floor = Math.min(floor, p.y);
  const grid = groundGrid(60);
  grid.position.y = floor;
  scene.add(grid);

  const camera = new PerspectiveCamera(40, 1, 0.05, 200);
  const controls = new OrbitControls(camera, canvas);
  controls.enableDamping = false;
  let dirty = true; // draw only when something changed
  controls.addEventListener('change', () => { dirty = true; });

  const labels = figures.map((f, i) => {
    const div = document.createElement('div');
    div.className = 'figure-label';
    div.style.color = kColors[i % kColors.length];
    div.textContent = f.motion.label;
    document.getElementById('labels').append(div);
    return div;
  });

  // ---- state
  let frame = 0;
  let playhead = 0; // frames, fractional while playing
  let playing = false;
  let speed = 1;
  let overlay = false;
  let follow = true;

  // Side by side: one behind the other along the way they walk, so that the side view shows
  // them next to each other (the first on the left), as the PNG strips do.
  function placeFigures() {
    figures.forEach((f, i) => {
      f.offset.copy(along).multiplyScalar(overlay ? 0 : (i - (figures.length - 1) / 2) * kSpacing);
    });
  }

  function followTarget() {
    const target = new Vector3();
    for (const f of figures) target.add(f.root());
    target.divideScalar(figures.length);
    target.y = floor + 0.9;
    return target;
  }

  // From the figures' right (they walk to the right), a little ahead and above.
  function resetCamera() {
    const target = followTarget();
    const width = overlay ? 1 : figures.length * kSpacing;
    const distance = 2.6 + width * 0.75;
    controls.target.copy(target);
    camera.position.copy(target)
      .addScaledVector(across, distance)
      .addScaledVector(along, distance * 0.25)
      .add(new Vector3(0, 0.35 + distance * 0.15, 0));
    controls.update();
    dirty = true;
  }

  // ---- controls
  const slider = document.getElementById('frame');
  slider.max = String(last);
  const readout = document.getElementById('readout');
  const playButton = document.getElementById('play');
  const lanes = document.getElementById('lanes');
  let accelerationMax = 0;
  for (const m of data.motions) for (const a of m.acceleration) if (a !== null) accelerationMax = Math.max(accelerationMax, a);
  accelerationMax = accelerationMax > 0 ? accelerationMax : 1;
  document.getElementById('acceleration-scale').textContent = `0-${accelerationMax.toFixed(1)} m/s²`;
  const cursors = data.motions.map((m, i) => {
    const { lane, cursor } = buildLane(m, i, Math.max(last, 1), accelerationMax, (f) => setFrame(f));
    lanes.append(lane);
    return cursor;
  });
  const keyframes = [...new Set(data.motions.flatMap((m) => m.keyframes || []))].sort((a, b) => a - b);

  function setFrame(value, fromPlayback = false) {
    frame = Math.min(Math.max(Math.round(value), 0), last);
    if (!fromPlayback) playhead = frame;
    slider.value = String(frame);
    for (const f of figures) f.show(frame);
    for (const c of cursors) { c.setAttribute('x1', frame); c.setAttribute('x2', frame); }
    const seconds = (frame / data.fps).toFixed(2);
    readout.textContent = `frame ${frame} / ${last} · ${seconds} s / ${(last / data.fps).toFixed(2)} s`;
    if (follow) {
      const target = followTarget();
      camera.position.add(target.clone().sub(controls.target));
      controls.target.copy(target);
      controls.update();
    }
    // The grid moves by whole cells under the figures, so it never ends.
    grid.position.x = Math.round(controls.target.x);
    grid.position.z = Math.round(controls.target.z);
    dirty = true;
  }

  function setPlaying(on) {
    playing = on;
    playButton.textContent = on ? 'Pause' : 'Play';
    playButton.setAttribute('aria-pressed', String(on));
  }

  slider.addEventListener('input', () => setFrame(Number(slider.value)));
  playButton.addEventListener('click', () => setPlaying(!playing));
  document.getElementById('speed').addEventListener('change', (e) => { speed = Number(e.target.value); });
  document.getElementById('back').addEventListener('click', () => setFrame(frame - 1));
  document.getElementById('forward').addEventListener('click', () => setFrame(frame + 1));
  document.getElementById('previous-key').addEventListener('click', () => {
    const before = keyframes.filter((k) => k < frame);
    if (before.length) setFrame(before[before.length - 1]);
  });
  document.getElementById('next-key').addEventListener('click', () => {
    const after = keyframes.find((k) => k > frame);
    if (after !== undefined) setFrame(after);
  });
  document.getElementById('overlay').addEventListener('change', (e) => {
    overlay = e.target.checked;
    placeFigures();
    setFrame(frame);
    resetCamera();
  });
  document.getElementById('follow').addEventListener('change', (e) => {
    follow = e.target.checked;
    if (follow) resetCamera();
  });
  document.addEventListener('keydown', (e) => {
    if (e.target instanceof HTMLInputElement && e.target.type !== 'range' && e.target.type !== 'checkbox') return;
    if (e.key === ' ') { e.preventDefault(); setPlaying(!playing); }
  });
  if (keyframes.length === 0) {
    document.getElementById('previous-key').disabled = true;
    document.getElementById('next-key').disabled = true;
  }

  // ---- drawing
  function resize() {
    const width = stage.clientWidth;
    const height = stage.clientHeight;
    renderer.setSize(width, height, false);
    camera.aspect = width / Math.max(height, 1);
    camera.updateProjectionMatrix();
    dirty = true;
  }
  window.addEventListener('resize', resize);

  const projected = new Vector3();
  function placeLabels() {
    figures.forEach((f, i) => {
      projected.copy(f.top()).add(new Vector3(0, 0.18, 0)).project(camera);
      const div = labels[i];
      div.style.left = `${((projected.x + 1) / 2) * stage.clientWidth}px`;
      div.style.top = `${((1 - projected.y) / 2) * stage.clientHeight}px`;
      div.style.display = projected.z < 1 ? '' : 'none';
    });
  }

  let previous = null;
  function tick(now) {
    if (playing && previous !== null) {
      playhead += ((now - previous) / 1000) * data.fps * speed;
      if (playhead > last) playhead = 0;
      if (Math.round(playhead) !== frame) setFrame(playhead, true);
      dirty = true; // while playing every animation frame is drawn (its rate is the page's)
    }
    previous = now;
    if (dirty) {
      renderer.render(scene, camera);
      placeLabels();
      dirty = false;
    }
    requestAnimationFrame(tick);
  }

  placeFigures();
  resize();
  setFrame(0);
  resetCamera();
  requestAnimationFrame(tick);

  // What the page shows, for scripts and tests (read-only views of the drawn state).
  window.sbViewer = {
    fps: data.fps,
    frames,
    frame: () => frame,
    playing: () => playing,
    skeletons: () => figures.map((f) => ({
      label: f.motion.label,
      file: f.motion.file,
      frames: f.frames(),
      joints: f.motion.joints.length,
      shownFrame: f.shownFrame,
      offset: f.offset.toArray(),
      drawnRoot: f.drawnJoint(0).toArray(),
    })),
    keyframeMarks: () => [...document.querySelectorAll('.lane')].map((lane) => [
      ...lane.querySelectorAll('.keyframe'),
    ].map((mark) => Number(mark.dataset.frame))),
  };
  document.body.dataset.ready = 'true';
}

main();
