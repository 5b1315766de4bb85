// winded preview page: the body (capsules from joint positions) and the head (morph targets
// driven by the ARKit curves) side by side, playing in sync, with the physiology and the four
// components plotted under them and controls that recompute the character on the server.
// Live mode (?live=ws://..., `winded preview --live`): the same views fed by a running
// `winded live --out ws://...` (see the "live mode" section below).
// Compute "in page" (?compute=page or the selector): the page's own copy of libwinded
// (WebAssembly, runtime/wasm) computes the face from the clip's poses (GET /api/poses) or
// from the live feed's joints, instead of showing the server's curves (the "in-page runtime"
// section below).
//
// Rendering choices, measured in this machine's headless Chromium (SwiftShader, no GPU):
// * one WebGL canvas, two viewports (scissor): one context, one frame pipeline;
// * morph targets blended on the CPU, sparse (only the vertices a target moves, only the
//   targets with a weight), normals blended from per-target normal deltas computed at load:
//   three.js's GPU morph path samples every target of every vertex from a texture, which in
//   software rendering costs more than the rest of the frame (16 fps against 30 with the
//   26,719-vertex ICT FaceKit head at 640x480);
// * the render scale adapts (0.5 to 1 of the device pixels) to hold 60 frames per second;
//   the page reports the frame rate and the scale in #fps (data-fps, data-scale).
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import uPlot from 'uplot';
import { MeshoptSimplifier } from 'meshoptimizer/simplifier';

const $ = (id) => document.getElementById(id);
const api = (p) => new URL(`./api/${p}`, location.href).href;
const params = new URLSearchParams(location.search);
// diagnostics: ?hide=body,head,ui skips drawing those parts (to see what a frame costs)
const hidden = new Set((params.get('hide') || '').split(',').filter(Boolean));

// ------------------------------------------------------------------ data

function decode(a) {
  const bin = atob(a.b64);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Float32Array(bytes.buffer);
}

function ingest(doc) {
  const s = {
    doc, generation: doc.generation, duration: doc.duration_s, pageFps: doc.page_fps,
    time: decode(doc.time_s), series: {}, arkitNames: doc.arkit.names, arkit: decode(doc.arkit.weights),
    K: doc.arkit.names.length, character: doc.character,
  };
  s.F = s.time.length;
  for (const ser of doc.series) s.series[ser.key] = { ...ser, data: decode(ser.data) };
  // breathing in the body view (winded.breath): chest extension, clavicle elevation, degrees
  s.breath = doc.breath ? { chest: decode(doc.breath.chest_deg), clav: decode(doc.breath.clavicle_deg) } : null;
  return s;
}

function ingestBody(doc) {
  return { key: doc.body_key, clips: doc.clips.map((c) => ({ ...c, pos: decode(c.positions), J: c.joints.length, n: c.positions.shape[0] })) };
}

async function fetchBody(key) {
  const doc = await (await fetch(api('body'))).json();
  if (doc.body_key !== key) return;  // a newer session came meanwhile; its own fetch follows
  state.body = ingestBody(doc);
  body.key = null;
}

// ------------------------------------------------------------------ state

const state = {
  session: null, body: null, t: 0, mode: 'session', playing: params.get('paused') === null, speed: 1, loop: true,
  breathing: true, fields: null, exportFormats: [], renderScale: 1, fpsHistory: [], drawnHistory: [], prof: { body: 0, face: 0, ui: 0, render: 0, n: 0 },
};

// ------------------------------------------------------------------ renderer and views

const canvas = $('gl');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: false, powerPreference: 'high-performance' });
renderer.outputColorSpace = THREE.SRGBColorSpace;
renderer.setScissorTest(true);
const maxScale = Math.min(window.devicePixelRatio || 1, 2);
state.renderScale = maxScale;
const adaptive = !params.has('scale') && !params.has('tris');

// body scene
const bodyScene = new THREE.Scene();
bodyScene.background = new THREE.Color(0x12161c);
bodyScene.fog = new THREE.Fog(0x12161c, 7, 16);
const bodyCam = new THREE.PerspectiveCamera(38, 1, 0.05, 60);
bodyScene.add(new THREE.HemisphereLight(0xdfe8ff, 0x2a2420, 1.6));
const bodySun = new THREE.DirectionalLight(0xffffff, 1.8);
bodySun.position.set(3, 6, 4);
bodyScene.add(bodySun);
const grid = new THREE.GridHelper(40, 80, 0x3a4452, 0x232a33);
bodyScene.add(grid);
const bodyControls = new OrbitControls(bodyCam, $('body-view'));
bodyControls.enableDamping = false;
bodyControls.enablePan = false;
bodyControls.minDistance = 1.5;
bodyControls.maxDistance = 12;

// head scene
const headScene = new THREE.Scene();
headScene.background = new THREE.Color(0x161a21);
const headCam = new THREE.PerspectiveCamera(24, 1, 0.01, 20);
headScene.add(new THREE.HemisphereLight(0xfff4ea, 0x30343c, 1.25));
const key = new THREE.DirectionalLight(0xfff1e6, 2.3);
key.position.set(0.6, 0.8, 1.0);
headScene.add(key);
const rim = new THREE.DirectionalLight(0x9fc4ff, 1.1);
rim.position.set(-1.0, 0.4, -0.6);
headScene.add(rim);
const headControls = new OrbitControls(headCam, $('head-view'));
headControls.enableDamping = false;
headControls.enablePan = false;

function layout() {
  viewsMoved++;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  renderer.setPixelRatio(state.renderScale);
  renderer.setSize(w, h, false);
  bodyCam.aspect = (w / 2) / h; bodyCam.updateProjectionMatrix();
  headCam.aspect = (w - Math.floor(w / 2)) / h; headCam.updateProjectionMatrix();
  const heights = plotHeights();
  plots.forEach((p, i) => { p.height = heights[i]; p.u.setSize({ width: plotWidth(), height: p.height }); });
}

// the plots share the space under the views (their legends sit inside them)
function plotHeights() {
  const avail = Math.max(240, $('plots').clientHeight - 4);
  const share = PLOT_GROUPS.map((g) => g.share);
  const total = share.reduce((a, b) => a + b, 0);
  return share.map((f) => Math.max(52, Math.floor((avail - 2 * share.length) * f / total)));
}

// ------------------------------------------------------------------ body view

const body = { key: null, bones: null, joints: null, head: null, loads: [], pose: null, follow: new THREE.Vector3(), followInit: false, radii: null, pairs: null };
const boneMat = new THREE.MeshLambertMaterial({ color: 0x8ea2bd });
const jointMat = new THREE.MeshLambertMaterial({ color: 0xff9a6e });
const headMat = new THREE.MeshLambertMaterial({ color: 0xc9d3e0 });
const loadMat = new THREE.MeshLambertMaterial({ color: 0xffc86b });
// low-poly on purpose: software rasterisation pays per triangle (the body is ~3k triangles)
const cylGeo = new THREE.CylinderGeometry(1, 1, 1, 8, 1, true);
const sphGeo = new THREE.SphereGeometry(1, 10, 7);
const headSphGeo = new THREE.SphereGeometry(1, 16, 12);
const boxGeo = new THREE.BoxGeometry(1, 1, 1);

function boneRadius(name) {
  const n = name.toLowerCase();
  if (/hip|pelvis|spine|chest|back|abdomen|waist|torso/.test(n)) return 0.075;
  if (/upleg|thigh|upperleg/.test(n)) return 0.058;
  if (/leg|calf|shin|knee|shank/.test(n)) return 0.045;
  if (/neck/.test(n)) return 0.045;
  if (/foot|toe|ankle/.test(n)) return 0.032;
  if (/clav|collar|shoulder/.test(n)) return 0.04;
  if (/forearm|lowerarm|elbow/.test(n)) return 0.032;
  if (/arm/.test(n)) return 0.038;
  if (/hand|wrist|finger|thumb|index|pinky|ring|middle/.test(n)) return 0.022;
  return 0.03;
}

function findJoint(names, patterns) {
  for (const re of patterns) {
    const i = names.findIndex((n) => re.test(n));
    if (i >= 0) return i;
  }
  return -1;
}

function buildBody(clip) {
  for (const o of [body.bones, body.joints, body.head, ...body.loads]) if (o) { bodyScene.remove(o); o.dispose?.(); }
  body.loads = [];
  // bones worth drawing: 2 cm or longer in the first frame (skeletons such as Character
  // Creator's carry dozens of zero-length twist and helper bones), not fingers, eyes or jaw
  const P0 = clip.pos, finger = /finger|thumb|index|middle|ring|pinky|carpal|nub|eye|jaw|teeth|tongue|twist|share|breast/i;
  const pairs = [];
  clip.parents.forEach((p, j) => {
    if (p < 0 || finger.test(clip.joints[j])) return;
    const len = Math.hypot(P0[j * 3] - P0[p * 3], P0[j * 3 + 1] - P0[p * 3 + 1], P0[j * 3 + 2] - P0[p * 3 + 2]);
    if (len >= 0.02) pairs.push([p, j]);
  });
  body.pairs = pairs;
  body.radii = pairs.map(([p]) => boneRadius(clip.joints[p]));
  body.jointList = [...new Set(pairs.flat())].filter((j) => !clip.end_site[j]);
  body.bones = new THREE.InstancedMesh(cylGeo, boneMat, Math.max(1, pairs.length));
  body.joints = new THREE.InstancedMesh(sphGeo, jointMat, Math.max(1, body.jointList.length));
  // the instances travel with the body: their bounds at creation would cull them away
  body.bones.frustumCulled = false;
  body.joints.frustumCulled = false;
  bodyScene.add(body.bones, body.joints);
  const names = clip.joints;
  body.headJoint = findJoint(names, [/^(.*[:_ ])?head$/i, /head/i]);
  if (body.headJoint >= 0 && clip.end_site[body.headJoint]) body.headJoint = -1;
  body.headTip = body.headJoint >= 0 ? clip.parents.findIndex((p) => p === body.headJoint) : -1;
  body.head = new THREE.Mesh(headSphGeo, headMat);
  bodyScene.add(body.head);
  body.hands = [findJoint(names, [/^(.*[:_ ])?left_?hand$/i, /^l_?hand$/i, /lefthand|l_hand|lwrist|left_wrist|hand_l/i]),
    findJoint(names, [/^(.*[:_ ])?right_?hand$/i, /^r_?hand$/i, /righthand|r_hand|rwrist|right_wrist|hand_r/i])];
  body.chest = findJoint(names, [/spine2|upperchest|chest2|spine1$/i, /chest/i, /spine/i]);
  body.loadMeshes = [new THREE.Mesh(sphGeo, loadMat), new THREE.Mesh(sphGeo, loadMat), new THREE.Mesh(boxGeo, loadMat)];
  for (const m of body.loadMeshes) { m.visible = false; bodyScene.add(m); }
  body.loads = body.loadMeshes;
  body.pose = new Float32Array(clip.J * 3);
  body.breath = breathRig(clip);
  body.key = clip;
}

// ------------------------------------------------------------------ breathing in the body view
// The server names the joints breathing moves (winded.breath.breath_joints: the chest bones, the
// clavicles, the thighs for the lateral axis); each turns its descendants about its own joint:
// the chest tilts back (about -left) by the chest curve, split over the chest bones, then each
// clavicle lifts its arm (about +-forward) by the clavicle curve, as the glb's `breathing` does.
function descendants(parents, j) {
  const out = [], inSet = new Uint8Array(parents.length);
  inSet[j] = 1;
  for (let k = j + 1; k < parents.length; k++) if (parents[k] >= 0 && inSet[parents[k]]) { inSet[k] = 1; out.push(k); }
  return out;
}

function breathRig(clip) {
  const bj = clip.breath_joints;
  if (!bj) return null;
  return {
    chest: bj.chest.map((j) => ({ j, kids: descendants(clip.parents, j) })),
    clavicles: bj.clavicles.map((j, side) => (j >= 0 ? { j, sign: side === 0 ? 1 : -1, kids: descendants(clip.parents, j) } : null)).filter(Boolean),
    thighs: bj.thighs,
  };
}

const _bq = new THREE.Quaternion(), _bl = new THREE.Vector3(), _bf = new THREE.Vector3(), _ba = new THREE.Vector3(), _bv = new THREE.Vector3(), _bp = new THREE.Vector3();

function turnAbout(P, pivotJ, kids, axis, deg) {
  if (!deg) return;
  _bq.setFromAxisAngle(axis, deg * Math.PI / 180);
  _bp.fromArray(P, pivotJ * 3);
  for (const k of kids) {
    _bv.fromArray(P, k * 3).sub(_bp).applyQuaternion(_bq).add(_bp);
    _bv.toArray(P, k * 3);
  }
}

function breathAt(t) {
  const s = state.session;
  if (!s || !s.breath || !s.breath.chest.length) return { chest: 0, clav: 0 };
  const x = Math.max(0, Math.min(s.breath.chest.length - 1, (t - s.time[0]) * s.pageFps));
  const i = Math.floor(x), i1 = Math.min(i + 1, s.breath.chest.length - 1), a = x - i;
  return { chest: s.breath.chest[i] * (1 - a) + s.breath.chest[i1] * a, clav: s.breath.clav[i] * (1 - a) + s.breath.clav[i1] * a };
}

function applyBreath(P, t) {
  const rig = body.breath;
  if (!rig || !state.breathing) return;
  const b = breathAt(t);
  const [l, r] = rig.thighs;
  _bl.set(P[l * 3] - P[r * 3], 0, P[l * 3 + 2] - P[r * 3 + 2]);  // left, square to world up
  if (_bl.lengthSq() < 1e-8) return;
  _bl.normalize();
  _bf.crossVectors(_bl, _Y);  // forward = left x up
  _bl.negate();               // extension: about -left
  for (const c of rig.chest) turnAbout(P, c.j, c.kids, _bl, b.chest / rig.chest.length);
  for (const c of rig.clavicles) turnAbout(P, c.j, c.kids, _ba.copy(_bf).multiplyScalar(c.sign), b.clav);
}

const _m = new THREE.Matrix4(), _q = new THREE.Quaternion(), _s = new THREE.Vector3(), _p = new THREE.Vector3();
const _a = new THREE.Vector3(), _b = new THREE.Vector3(), _d = new THREE.Vector3(), _Y = new THREE.Vector3(0, 1, 0);

function clipAt(t) {
  const clips = state.body.clips;
  let i = 0;
  while (i + 1 < clips.length && t >= clips[i + 1].start_s) i++;
  return clips[i];
}

function samplePose(clip, t, out) {
  let local = t - clip.start_s;
  if (local < clip.end_s - clip.start_s) local = ((local % clip.clip_duration_s) + clip.clip_duration_s) % clip.clip_duration_s;
  else local = clip.clip_duration_s;          // rest after the clip: hold the last pose
  const f = Math.min(local * clip.fps, clip.n - 1);
  const f0 = Math.floor(f), f1 = Math.min(f0 + 1, clip.n - 1), a = f - f0;
  const n3 = clip.J * 3, p = clip.pos, o0 = f0 * n3, o1 = f1 * n3;
  for (let i = 0; i < n3; i++) out[i] = p[o0 + i] * (1 - a) + p[o1 + i] * a;
}

function updateBody(t) {
  const clip = clipAt(t);
  if (body.key !== clip) buildBody(clip);
  samplePose(clip, t, body.pose);
  applyBreath(body.pose, t);
  drawPose(body.pose, state.session.character);
}

// body.pose (J*3, m, Y up) -> the instanced capsules and joints, the loads, the camera
function drawPose(P, ch) {
  body.pairs.forEach(([pa, ch], k) => {
    _a.fromArray(P, pa * 3); _b.fromArray(P, ch * 3);
    _d.subVectors(_b, _a);
    const len = _d.length();
    const r = body.radii[k];
    if (len < 1e-4) { _m.makeScale(0, 0, 0); body.bones.setMatrixAt(k, _m); return; }
    _q.setFromUnitVectors(_Y, _d.multiplyScalar(1 / len));
    _p.addVectors(_a, _b).multiplyScalar(0.5);
    _m.compose(_p, _q, _s.set(r, len, r));
    body.bones.setMatrixAt(k, _m);
  });
  body.jointList.forEach((j, k) => {
    _m.makeScale(0.032, 0.032, 0.032).setPosition(P[j * 3], P[j * 3 + 1], P[j * 3 + 2]);
    body.joints.setMatrixAt(k, _m);
  });
  body.bones.instanceMatrix.needsUpdate = true;
  body.joints.instanceMatrix.needsUpdate = true;
  if (body.headJoint >= 0) {
    _a.fromArray(P, body.headJoint * 3);
    if (body.headTip >= 0) { _b.fromArray(P, body.headTip * 3); _a.lerp(_b, 0.45); } else _a.y += 0.08;
    body.head.position.copy(_a);
    body.head.scale.setScalar(0.105);
    body.head.visible = true;
  } else body.head.visible = false;
  // carried loads: a sphere per hand, a box on the back, sized by mass (water density)
  const kg = [ch.load_left || 0, ch.load_right || 0, ch.load_back || 0];
  const at = [body.hands[0], body.hands[1], body.chest];
  for (let k = 0; k < 3; k++) {
    const m = body.loadMeshes[k];
    m.visible = kg[k] > 0 && at[k] >= 0;
    if (!m.visible) continue;
    const size = Math.cbrt(kg[k] / 1000) * (k === 2 ? 1.0 : 0.62);
    m.position.fromArray(P, at[k] * 3);
    if (k === 2) { m.position.z -= 0.16; m.scale.set(size * 1.2, size * 1.5, size * 0.8); } else { m.position.y -= size * 0.8; m.scale.setScalar(size); }
  }
  // camera follows the hips across the floor
  _a.fromArray(P, 0);
  if (!body.followInit) {
    body.follow.set(_a.x, 0.95, _a.z);
    bodyControls.target.copy(body.follow);
    bodyCam.position.set(body.follow.x + 1.7, 1.35, body.follow.z + 2.45);
    body.followInit = true;
  }
  const prev = _b.copy(body.follow);
  const far = Math.hypot(_a.x - body.follow.x, _a.z - body.follow.z) > 2.5;  // a jump in time: snap
  const k = far ? 1 : 0.2;
  body.follow.x += (_a.x - body.follow.x) * k;
  body.follow.z += (_a.z - body.follow.z) * k;
  _d.subVectors(body.follow, prev);
  bodyCam.position.add(_d);
  bodyControls.target.copy(body.follow);
  bodyControls.update();
}

// ------------------------------------------------------------------ head with CPU morphing

const face = { mesh: null, morph: null, targetNames: [], column: null, weights: null };

function vertexNormals(pos, index, out) {
  out.fill(0);
  for (let t = 0; t < index.length; t += 3) {
    const a = index[t] * 3, b = index[t + 1] * 3, c = index[t + 2] * 3;
    const ux = pos[b] - pos[a], uy = pos[b + 1] - pos[a + 1], uz = pos[b + 2] - pos[a + 2];
    const vx = pos[c] - pos[a], vy = pos[c + 1] - pos[a + 1], vz = pos[c + 2] - pos[a + 2];
    const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    out[a] += nx; out[a + 1] += ny; out[a + 2] += nz;
    out[b] += nx; out[b + 1] += ny; out[b + 2] += nz;
    out[c] += nx; out[c + 1] += ny; out[c + 2] += nz;
  }
  for (let i = 0; i < out.length; i += 3) {
    const l = Math.hypot(out[i], out[i + 1], out[i + 2]) || 1;
    out[i] /= l; out[i + 1] /= l; out[i + 2] /= l;
  }
}

class CpuMorph {
  // Sparse linear blend of position and normal deltas; mesh.morphTargetInfluences stays the
  // public view of the weights (tests and tools read it), the GPU never sees morph attributes.
  constructor(mesh) {
    const g = mesh.geometry;
    this.mesh = mesh;
    this.pos = g.attributes.position;
    if (!g.attributes.normal) g.computeVertexNormals();
    this.nor = g.attributes.normal;
    this.base = this.pos.array.slice();
    const index = g.index ? g.index.array : Uint32Array.from({ length: this.pos.count }, (_, i) => i);
    this.baseN = new Float32Array(this.base.length);
    vertexNormals(this.base, index, this.baseN);
    this.nor.array.set(this.baseN);
    const dict = mesh.morphTargetDictionary || {};
    this.names = Object.keys(dict).sort((a, b) => dict[a] - dict[b]);
    const deltas = (g.morphAttributes.position || []).map((a) => a.array);
    const tmp = new Float32Array(this.base.length), tmpN = new Float32Array(this.base.length);
    let lo = Infinity, hi = -1;
    this.targets = deltas.map((d) => {
      if (!g.morphTargetsRelative) { const r = new Float32Array(d.length); for (let i = 0; i < d.length; i++) r[i] = d[i] - this.base[i]; d = r; }
      for (let i = 0; i < d.length; i++) tmp[i] = this.base[i] + d[i];
      vertexNormals(tmp, index, tmpN);
      const idx = [];
      for (let v = 0; v < this.pos.count; v++) {
        const i = v * 3;
        const dp = Math.abs(d[i]) + Math.abs(d[i + 1]) + Math.abs(d[i + 2]);
        const dn = Math.abs(tmpN[i] - this.baseN[i]) + Math.abs(tmpN[i + 1] - this.baseN[i + 1]) + Math.abs(tmpN[i + 2] - this.baseN[i + 2]);
        if (dp > 1e-7 || dn > 1e-4) idx.push(v);
      }
      const n = idx.length, vi = new Uint32Array(idx), dP = new Float32Array(n * 3), dN = new Float32Array(n * 3);
      for (let k = 0; k < n; k++) {
        const i = vi[k] * 3;
        for (let c = 0; c < 3; c++) { dP[k * 3 + c] = d[i + c]; dN[k * 3 + c] = tmpN[i + c] - this.baseN[i + c]; }
      }
      if (n) { lo = Math.min(lo, vi[0]); hi = Math.max(hi, vi[n - 1]); }
      return { vi, dP, dN };
    });
    this.range = hi >= 0 ? [lo * 3, (hi - lo + 1) * 3] : [0, 0];
    g.morphAttributes = {};
    mesh.morphTargetInfluences = new Array(this.targets.length).fill(0);
    this.applied = new Float32Array(this.targets.length).fill(-1);
    this.pos.setUsage(THREE.DynamicDrawUsage);
    this.nor.setUsage(THREE.DynamicDrawUsage);
  }

  apply() {
    const w = this.mesh.morphTargetInfluences;
    let changed = false;
    for (let k = 0; k < w.length; k++) if (Math.abs(w[k] - this.applied[k]) > 1e-4) { changed = true; break; }
    if (!changed) return false;
    const P = this.pos.array, N = this.nor.array;
    const [start, count] = this.range;
    P.set(this.base.subarray(start, start + count), start);
    N.set(this.baseN.subarray(start, start + count), start);
    for (let k = 0; k < w.length; k++) {
      const wk = w[k];
      this.applied[k] = wk;
      if (wk === 0) continue;
      const { vi, dP, dN } = this.targets[k];
      for (let j = 0, n = vi.length; j < n; j++) {
        const i = vi[j] * 3, q = j * 3;
        P[i] += wk * dP[q]; P[i + 1] += wk * dP[q + 1]; P[i + 2] += wk * dP[q + 2];
        N[i] += wk * dN[q]; N[i + 1] += wk * dN[q + 1]; N[i + 2] += wk * dN[q + 2];
      }
    }
    for (const a of [this.pos, this.nor]) { a.clearUpdateRanges(); a.addUpdateRange(start, count); a.needsUpdate = true; }
    return true;
  }
}

// Quality ladder: (render scale, head triangles drawn).  Software rasterisation pays per
// triangle and per pixel (measured: the ICT FaceKit head alone, 478x352, drew at 25-43 fps
// with its 52,220 triangles and at 48-57 fps with 30 % of them); the page starts at the top
// and steps down while it cannot hold 60 fps, up again when it has held it for 8 s.  At the
// size of the head view, 16k triangles are hard to tell from the full mesh; 6k show facets.
const LADDER = [[1, 16000], [0.875, 14000], [0.75, 12000], [0.625, 10000], [0.5, 8000], [0.5, 6000]];
const fixedTris = params.has('tris') ? +params.get('tris') : null;

async function simplifyHead(mesh, morph, targetTriangles) {
  // meshoptimizer collapses edges onto existing vertices, so the vertex buffer and the morph
  // targets stay as they are: only the index buffer is replaced.  The largest targets' deltas
  // are attributes of the error metric, so the parts that move (lips, lids) keep their detail;
  // open borders (mouth and eye openings, separate parts) are locked.
  const g = mesh.geometry;
  const full = face.fullIndex;
  if (!full || !targetTriangles || full.length / 3 <= targetTriangles) return full;
  await MeshoptSimplifier.ready;
  const pos = morph.base, nv = morph.pos.count;
  const scale = MeshoptSimplifier.getScale(pos, 3);
  const ranked = morph.targets.map((t, k) => {
    let m = 0;
    for (let i = 0; i < t.dP.length; i++) m = Math.max(m, Math.abs(t.dP[i]));
    return [k, m];
  }).filter(([, m]) => m > 0).sort((a, b) => b[1] - a[1]).slice(0, 10);
  const A = ranked.length * 3;
  const attrs = new Float32Array(nv * Math.max(A, 1));
  ranked.forEach(([k], j) => {
    const { vi, dP } = morph.targets[k];
    for (let q = 0; q < vi.length; q++) for (let c = 0; c < 3; c++) attrs[vi[q] * A + j * 3 + c] = dP[q * 3 + c];
  });
  const weights = new Array(A).fill(1 / scale);
  const [out] = A
    ? MeshoptSimplifier.simplifyWithAttributes(full, pos, 3, attrs, A, weights, null,
      Math.floor(targetTriangles) * 3, 0.02, ['LockBorder'])
    : MeshoptSimplifier.simplify(full, pos, 3, Math.floor(targetTriangles) * 3, 0.02, ['LockBorder']);
  return out;
}

const lods = new Map();  // triangles -> simplified index (Uint32Array)
async function setHeadTriangles(n) {
  const g = face.mesh.geometry;
  if (!face.fullIndex) return;
  if (!lods.has(n)) lods.set(n, await simplifyHead(face.mesh, face.morph, n));
  const idx = lods.get(n);
  if (g.index && g.index.array === idx) return;
  g.setIndex(new THREE.BufferAttribute(idx, 1));
  face.triangles = idx.length / 3;
  viewsMoved++;
  headLabel();
}

function headLabel() {
  const src = state.session.doc.head.source.split('/').filter(Boolean).pop();
  $('head-label').textContent = `face · ${src} · ${face.targetNames.length} morph targets · ` +
    `${Math.round(face.triangles / 1000)}k of ${Math.round(face.fullTriangles / 1000)}k triangles drawn`;
}

// Interior surfaces (mouth socket, tongue, the inside of the lips) would be lit like the skin
// and read as a tongue stuck out; without shadows, darken the vertices whose normal points
// back into the head (a crude ambient occlusion, computed once on the neutral face).
function darkenCavities(mesh, morph) {
  const col = mesh.geometry.attributes.color;
  const box = new THREE.Box3().setFromBufferAttribute(mesh.geometry.attributes.position);
  const c = box.getCenter(new THREE.Vector3());
  const P = morph.base, N = morph.baseN, C = col.array, cs = col.itemSize;
  for (let v = 0; v < col.count; v++) {
    const i = v * 3;
    const dx = P[i] - c.x, dy = (P[i + 1] - c.y) * 0.5, dz = P[i + 2] - c.z;
    const l = Math.hypot(dx, dy, dz) || 1;
    const out = (N[i] * dx + N[i + 1] * dy + N[i + 2] * dz) / l;  // 1 facing out, -1 facing in
    const k = out >= 0.15 ? 1 : Math.max(0.18, 0.18 + 0.82 * (out + 0.6) / 0.75);
    for (let ch = 0; ch < 3; ch++) C[v * cs + ch] *= Math.min(1, k);
  }
  col.needsUpdate = true;
}

async function loadHead() {
  const gltf = await new GLTFLoader().loadAsync(api('head.glb'));
  let mesh = null;
  gltf.scene.traverse((o) => { if (!mesh && o.isMesh && o.morphTargetDictionary) mesh = o; });
  if (!mesh) throw new Error('the head has no mesh with morph targets');
  const hasColors = !!mesh.geometry.attributes.color;
  const mat = (params.get('material') === 'standard')
    ? new THREE.MeshStandardMaterial({ vertexColors: hasColors, color: hasColors ? 0xffffff : 0xd9a58c, roughness: 0.62, metalness: 0 })
    : new THREE.MeshLambertMaterial({ vertexColors: hasColors, color: hasColors ? 0xffffff : 0xd9a58c });
  mesh.material = mat;
  face.morph = new CpuMorph(mesh);
  face.mesh = mesh;
  if (hasColors && !params.has('nocavity')) darkenCavities(mesh, face.morph);
  face.fullIndex = mesh.geometry.index ? new Uint32Array(mesh.geometry.index.array) : null;
  face.fullTriangles = face.fullIndex ? face.fullIndex.length / 3 : 0;
  face.triangles = face.fullTriangles;
  face.targetNames = face.morph.names;
  headScene.add(gltf.scene);
  // frame the face: 3/4 front view, the head filling most of the view's height
  const box = new THREE.Box3().setFromObject(gltf.scene);
  const c = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3());
  const d = (size.y * 0.5) / Math.tan(THREE.MathUtils.degToRad(headCam.fov) / 2) / 0.86;
  const yaw = THREE.MathUtils.degToRad(18);
  headCam.position.set(c.x + Math.sin(yaw) * d, c.y + size.y * 0.06, c.z + Math.cos(yaw) * d);
  headCam.near = d / 20; headCam.far = d * 10; headCam.updateProjectionMatrix();
  headControls.target.copy(c);
  headControls.minDistance = d * 0.4; headControls.maxDistance = d * 3;
  headControls.update();
  key.position.set(c.x + d * 0.6, c.y + d * 0.8, c.z + d);
  rim.position.set(c.x - d, c.y + d * 0.4, c.z - d * 0.6);
}

function mapFaceColumns() {
  // head target name -> column of the session's ARKit weights (names compared in lower case)
  const s = state.session;
  const col = new Map(s.arkitNames.map((n, k) => [n.toLowerCase(), k]));
  face.column = face.targetNames.map((n) => col.has(n.toLowerCase()) ? col.get(n.toLowerCase()) : -1);
}

function updateFace(t) {
  const s = state.session;
  if (!face.mesh) return;
  const f = Math.max(0, Math.min(t * s.pageFps, s.F - 1));
  const f0 = Math.floor(f), f1 = Math.min(f0 + 1, s.F - 1), a = f - f0;
  const W = s.arkit, K = s.K, w = face.mesh.morphTargetInfluences;
  for (let k = 0; k < face.column.length; k++) {
    const c = face.column[k];
    w[k] = c < 0 ? 0 : W[f0 * K + c] * (1 - a) + W[f1 * K + c] * a;
  }
  face.morph.apply();
}

// ------------------------------------------------------------------ plots

const plots = [];
const PLOT_GROUPS = [
  { group: 'power', share: 0.9, colors: { power_w_per_kg: '#ffb45c' }, title: 'mechanics' },
  { group: 'heart', share: 1, colors: { hr_bpm: '#ff6b6b', nhr: '#ffd0d0' }, scales: { nhr: [0, 1] } },
  { group: 'breath', share: 1, colors: { respiration_rate_bpm: '#5cc8ff', epoc_ml_kg: '#b48cff' } },
  { group: 'components', share: 1.3, colors: { mouth_stretch: '#ff8a5c', mouth_open: '#ffd35c', eye_squint: '#6be38e', brows: '#5cc8ff' }, fixed: [-1, 1] },
];

function plotWidth() { return Math.max(300, $('plots').clientWidth); }

function fmtUnit(u) { return u === '1' || u.startsWith('1 ') ? '' : ` (${u})`; }

const AXIS_STYLE = { stroke: '#8a94a3', grid: { stroke: '#232a33', width: 1 }, ticks: { stroke: '#2a303a', width: 1, size: 4 }, font: '11px system-ui, sans-serif', labelFont: '11px system-ui, sans-serif' };

// One uPlot per plot group, for the session view and the live view alike: they differ only in
// their series, their x range and whether gaps are drawn across.
function plotPanels(seriesOf, xRange, seriesExtra) {
  const host = $('plots');
  host.textContent = '';
  plots.length = 0;
  host.appendChild(plotCursor);
  const heights = plotHeights();
  const panels = [];
  for (const [gi, g] of PLOT_GROUPS.entries()) {
    const series = seriesOf(g);
    if (!series.length) continue;
    const el = document.createElement('div');
    el.className = 'plot';
    el.dataset.group = g.group;
    host.appendChild(el);
    const scaleOf = (x, i) => (i === 0 ? 'y' : (g.scales && g.scales[x.key] ? x.key : (g.group === 'components' ? 'y' : `y${i}`)));
    const scales = { x: { time: false, range: xRange }, y: g.fixed ? { range: g.fixed } : { auto: true } };
    series.forEach((x, i) => { const sc = scaleOf(x, i); if (sc !== 'y') scales[sc] = g.scales && g.scales[x.key] ? { range: g.scales[x.key] } : { auto: true }; });
    const axes = [{ ...AXIS_STYLE, size: g.group === 'components' ? 26 : 14, values: g.group === 'components' ? (u, v) => v.map((x) => `${x} s`) : (u, v) => v.map(() => ''), gap: 3 },
      { ...AXIS_STYLE, scale: 'y', size: 48, gap: 4 }];
    const right = series.map((x, i) => scaleOf(x, i)).find((sc) => sc !== 'y');
    // every plot reserves the same right-axis width, so that all share one x geometry
    axes.push(right ? { ...AXIS_STYLE, scale: right, side: 1, size: 40, gap: 4, grid: { show: false } }
      : { ...AXIS_STYLE, scale: 'y', side: 1, size: 40, grid: { show: false }, ticks: { show: false }, values: (u, v) => v.map(() => '') });
    const opts = {
      width: plotWidth(), height: heights[gi], pxAlign: 0,
      cursor: { show: false, drag: { x: false, y: false } },
      legend: { show: true, live: false },
      scales, axes,
      series: [{}, ...series.map((x, i) => ({ label: `${x.label}${fmtUnit(x.unit)}`, stroke: g.colors[x.key] || '#ccc', width: 1.4, scale: scaleOf(x, i), points: { show: false }, ...seriesExtra }))],
    };
    panels.push({ g, el, series, opts, height: heights[gi] });
  }
  return panels;
}

function buildPlots() {
  const s = state.session;
  for (const { g, el, series, opts, height } of plotPanels((g) => Object.values(s.series).filter((x) => x.group === g.group), [0, s.duration], {})) {
    const data = [Array.from(s.time), ...series.map((x) => Array.from(x.data))];
    const u = new uPlot(opts, data, el);
    const scrub = (e) => { if (e.buttons !== 1 && e.type !== 'pointerdown') return; setTime(u.posToVal(e.offsetX, 'x')); };
    u.over.addEventListener('pointerdown', scrub);
    u.over.addEventListener('pointermove', scrub);
    plots.push({ u, el, keys: series.map((x) => x.key), height, group: g.group });
  }
}

function updatePlotData() {
  const s = state.session;
  for (const p of plots) {
    p.u.setScale('x', { min: 0, max: s.duration });
    p.u.setData([Array.from(s.time), ...p.keys.map((k) => Array.from(s.series[k].data))]);
  }
}

// One cursor line over all the plots (they share the x geometry): a single composited layer
// moved by a transform.  One cursor per plot cost more than the whole WebGL frame here,
// because every moved element re-rasters the plot tiles under it in software.
const plotCursor = document.createElement('div');
plotCursor.className = 'plot-cursor';
let cursorX = -1;
function updateCursors(t) {
  const p = plots[0];
  if (!p) return;
  const x = Math.round((p.u.over.offsetLeft + p.u.valToPos(t, 'x')) * 2) / 2;
  if (x === cursorX) return;
  cursorX = x;
  plotCursor.style.transform = `translateX(${x}px)`;
}

// ------------------------------------------------------------------ transport

function setTime(t) {
  const s = state.session;
  state.t = Math.max(0, Math.min(s.duration, t));
  lastTransport = 0;  // show the new time at the next frame
}

function setPlaying(on) {
  state.playing = on;
  $('play').textContent = on ? '❚❚' : '▶';
  $('play').dataset.playing = on ? '1' : '0';
}

$('play').addEventListener('click', () => setPlaying(!state.playing));
$('scrub').addEventListener('input', (e) => setTime(+e.target.value));
$('speed').addEventListener('change', (e) => { state.speed = +e.target.value; });
$('loop').addEventListener('change', (e) => { state.loop = e.target.checked; });
window.addEventListener('keydown', (e) => {
  if (e.target.closest('input[type=number], input[type=text], select') || state.mode === 'live') return;
  if (e.code === 'Space') { e.preventDefault(); setPlaying(!state.playing); }
  if (e.code === 'ArrowRight') setTime(state.t + 1);
  if (e.code === 'ArrowLeft') setTime(state.t - 1);
});

function updateTransport() {
  const s = state.session;
  const sc = $('scrub');
  sc.max = s.duration.toFixed(3);
  if (document.activeElement !== sc) sc.value = state.t.toFixed(3);
  $('time').textContent = `${state.t.toFixed(1).padStart(5)} / ${s.duration.toFixed(1)} s`;
  const clip = clipAt(state.t);
  $('readout').textContent = clip.name + (state.t >= clip.end_s ? '  (rest)' : '');
  const f = Math.min(s.F - 1, Math.round(state.t * s.pageFps));
  const v = (k) => s.series[k] ? s.series[k].data[f] : NaN;
  $('face-readout').textContent = `HR ${v('hr_bpm').toFixed(0)} bpm  NHR ${v('nhr').toFixed(2)}\n` +
    `${v('power_w_per_kg').toFixed(1)} W/kg  ${v('respiration_rate_bpm').toFixed(0)} br/min`;
}

// ------------------------------------------------------------------ controls

const form = $('character');
const exprInputs = [0, 1, 2, 3].map((i) => $(`expr${i}`));

function fmtValue(field, v) {
  if (field === 'height') return `${(+v).toFixed(2)} m`;
  if (field === 'mass' || field.startsWith('load')) return `${(+v).toFixed(1)} kg`;
  if (field === 'training_level') return (+v).toFixed(1);
  if (field === 'expressiveness') return `${(+v).toFixed(2)}×`;
  return String(Math.round(+v));
}

function setupControls(fields) {
  for (const input of form.querySelectorAll('[data-field], [data-expr]')) {
    const field = input.dataset.field || 'expressiveness';
    const spec = fields[field];
    if (!spec) continue;
    if (input.tagName === 'SELECT') {
      input.textContent = '';
      for (const c of spec.choices) { const o = document.createElement('option'); o.value = c; o.textContent = c; input.appendChild(o); }
    } else if (input.type === 'range') {
      input.min = spec.slider_min ?? spec.min; input.max = spec.slider_max ?? spec.max; input.step = spec.step;
    } else {
      input.min = spec.min; input.max = spec.max; input.step = spec.step;
    }
  }
}

function showValues(ch) {
  for (const input of form.querySelectorAll('[data-field]')) {
    const field = input.dataset.field;
    let v = ch[field];
    if (field === 'height') {
      $('height-auto').checked = v === null;
      input.disabled = v === null;
      if (v === null) { input.value = input.value || 1.75; } else input.value = v;
    } else input.value = v;
  }
  exprInputs.forEach((el, i) => { el.value = ch.expressiveness[i]; });
  refreshOutputs();
}

function refreshOutputs() {
  for (const out of form.querySelectorAll('output')) {
    const input = $(out.htmlFor.value);
    const field = input.dataset.field || 'expressiveness';
    out.textContent = field === 'height' && $('height-auto').checked ? 'skeleton' : fmtValue(field, input.value);
  }
}

function collect() {
  const num = (id) => +$(id).value;
  return {
    age: num('age'), sex: $('sex').value, height: $('height-auto').checked ? null : num('height'),
    mass: num('mass'), training_level: num('training_level'), heart_model: $('heart_model').value,
    expressiveness: exprInputs.map((el) => +el.value),
    load_left: num('load_left'), load_right: num('load_right'), load_back: num('load_back'),
    seed: Math.max(0, Math.round(num('seed')) || 0),
  };
}

let debounce = null;
function scheduleRecompute() { clearTimeout(debounce); debounce = setTimeout(recompute, 120); }
form.addEventListener('input', (e) => {
  if (e.target.id === 'height-auto') $('height').disabled = e.target.checked;
  refreshOutputs();
  scheduleRecompute();
});
$('reseed').addEventListener('click', () => { $('seed').value = Math.floor(Math.random() * 100000); scheduleRecompute(); });

function setStatus(kind, text) {
  const el = $('status');
  el.dataset.state = kind;
  el.textContent = text;
}

function message(text, isError = false) {
  const el = $('message');
  el.textContent = text;
  el.classList.toggle('error', isError);
}

let requestCount = 0;
async function recompute() {
  const body = collect();
  const sent = performance.now();
  const n = ++requestCount;
  setStatus('busy', 'recomputing…');
  try {
    const r = await fetch(api('character'), { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) });
    const doc = await r.json();
    if (!r.ok) { setStatus('error', 'not applied'); message(doc.error || `HTTP ${r.status}`, true); return; }
    if (doc.status === 'superseded' || doc.generation <= state.session.generation) return;  // a newer answer comes
    const t0 = performance.now();
    await applySession(ingest(doc));
    const ms = performance.now() - sent;
    if (n === requestCount) setStatus('ok', `updated in ${ms.toFixed(0)} ms`);
    message(`pipeline ${(doc.timing.compute_s * 1000).toFixed(0)} ms, page ${(performance.now() - t0).toFixed(0)} ms; ` + summaryText(doc.summary));
  } catch (err) {
    setStatus('error', 'server unreachable');
    message(String(err), true);
  }
}

function summaryText(s) {
  return `peak HR ${s.peak_hr_bpm.toFixed(0)} bpm, NHR ${s.peak_nhr.toFixed(2)}, EPOC ${s.peak_epoc_ml_kg.toFixed(1)} ml/kg, ${s.puffs} puffs, ${s.gulps} gulps`;
}

$('export').addEventListener('click', () => {
  const fmt = $('export-format').value;
  const a = document.createElement('a');
  a.href = api(`export?format=${encodeURIComponent(fmt)}`);
  a.download = '';
  document.body.appendChild(a);
  a.click();
  a.remove();
  message(`exporting ${fmt}…`);
});

// ------------------------------------------------------------------ session

async function applySession(s) {
  const first = !state.session;
  inpage.server = s;
  if (inpage.on) s = await pageSession(s);  // the character changed: new options, same poses
  state.session = s;
  if (!state.body || state.body.key !== s.doc.body_key) await fetchBody(s.doc.body_key);
  $('status').dataset.generation = String(s.generation);
  if (first) buildPlots(); else updatePlotData();
  mapFaceColumns();
  if (state.t > s.duration) state.t = 0;
  $('clip-name').textContent = s.doc.clips.map((c) => c.name).join(' → ');
  $('summary').textContent = `${s.duration.toFixed(1)} s · ` + summaryText(s.doc.summary);
}

// ------------------------------------------------------------------ in-page runtime
//
// "compute: in page": libwinded compiled to WebAssembly (vendor/winded/winded-runtime.mjs,
// copied there by web/build.mjs when runtime/wasm/build.sh has built it) runs the live
// pipeline in the page.  Session mode: GET /api/poses gives the session as a pose stream
// (per session frame a clip pose or a rest) and the character's options; the page pushes the
// poses up to the playhead as it plays (a seek backwards starts the character again from the
// first frame: the pipeline is causal) and plots and shows what it computed, no server work
// per frame.  These are the live pipeline's curves (winded live's; tests hold them to the
// Python StreamingPipeline within 1e-6), not the offline session's zero-phase ones.  Live
// mode: each feed frame's joints (joints_m, world positions) go to an in-page character
// (world mode, swing from positions) and the face, HR and curves shown are the page's.

const inpage = { on: params.get('compute') === 'page', rt: null, ch: null, S: null, k: 0, server: null, lastPlot: 0,
  live: null, liveErrors: 0, liveOut: [] };
const PAGE_SERIES = { power_w_per_kg: 'power_w_per_kg', hr_bpm: 'hr_bpm', nhr: 'nhr',
  respiration_rate_bpm: 'respiration_rate_bpm', epoc_ml_kg: 'epoc_ml_kg' };
const COMPONENT_KEYS = ['mouth_stretch', 'mouth_open', 'eye_squint', 'brows'];

function decodeAny(a) {
  if (!a.dtype || a.dtype === '<f4') return decode(a);
  const bin = atob(a.b64), bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Float64Array(bytes.buffer);
}

async function pageRuntime() {
  if (!inpage.rt) {
    let mod;
    try { mod = await import('./vendor/winded/winded-runtime.mjs'); } catch {
      throw new Error('the in-page runtime is not built: run runtime/wasm/build.sh, then npm --prefix web run build (install.sh does both when clang, lld and wasi-libc are there)');
    }
    inpage.rt = await mod.load();
  }
  return inpage.rt;
}

// a session object like ingest()'s, filled by the page's runtime as it computes
async function pageSession(server) {
  const rt = await pageRuntime();
  const doc = await (await fetch(api('poses'))).json();
  const t = decodeAny(doc.t_s), N = t.length, B = doc.bones.length;
  inpage.S = { doc, t, poseOf: decodeAny(doc.pose_of), pos: decodeAny(doc.positions), rot: decodeAny(doc.rotations), B, N };
  const s = {
    doc: server.doc, generation: server.generation, duration: server.duration, character: server.character,
    pageFps: doc.fps, time: Float32Array.from(t), F: N, arkitNames: rt.arkitNames, K: rt.arkitNames.length,
    arkit: new Float32Array(N * rt.arkitNames.length), series: {}, computed: 0, inPage: true,
    // the body view's breathing (server curves) where they share the frame rate
    breath: server.pageFps === doc.fps ? server.breath : null,
    // the exact (float64) outputs, for tests and tools
    exact: { arkit: new Float64Array(N * rt.arkitNames.length), components: new Float64Array(N * 4) },
  };
  for (const [key, ser] of Object.entries(server.series)) s.series[key] = { ...ser, data: new Float32Array(N) };
  for (const key of Object.keys(PAGE_SERIES)) s.exact[key] = new Float64Array(N);
  pageRestart();
  return s;
}

function pageRestart() {
  const S = inpage.S;
  inpage.ch?.destroy();
  const p0 = S.poseOf.findIndex((p) => p >= 0);
  inpage.ch = inpage.rt.createCharacter({ bones: S.doc.bones, rest: S.pos.subarray(3 * S.B * S.poseOf[p0], 3 * S.B * (S.poseOf[p0] + 1)),
    mode: 'world', options: S.doc.options });
  inpage.k = 0;
  inpage.pushed = false;
}

function pageStep(i) {
  const S = inpage.S, s = state.session, p = S.poseOf[i], t = S.t[i], B = S.B;
  if (p < 0 && !inpage.pushed) return;  // nothing to rest from yet
  const f = p < 0 ? inpage.ch.idle(t)
    : inpage.ch.pushWorld(S.pos.subarray(3 * B * p, 3 * B * (p + 1)), S.rot.subarray(4 * B * p, 4 * B * (p + 1)), t);
  inpage.pushed = true;
  s.arkit.set(f.arkit, i * s.K);
  s.exact.arkit.set(f.arkit, i * s.K);
  s.exact.components.set(f.componentValues, 4 * i);
  for (const key of Object.keys(PAGE_SERIES)) { s.exact[key][i] = f[key]; if (s.series[key]) s.series[key].data[i] = f[key]; }
  COMPONENT_KEYS.forEach((c, j) => { if (s.series[c]) s.series[c].data[i] = f.componentValues[j]; });
  s.computed = Math.max(s.computed, i + 1);
}

// compute the stream through time t (and one frame more: the face interpolates towards it)
function pageAdvance(t) {
  const s = state.session, S = inpage.S;
  if (!s || !s.inPage || !S) return;
  const target = Math.min(S.N, Math.floor(t * s.pageFps + 1e-6) + 2);
  if (target < inpage.k - 2) pageRestart();  // a seek backwards (or the loop): the pipeline is causal
  while (inpage.k < target) pageStep(inpage.k++);
}

async function setCompute(mode) {
  const sel = $('compute');
  try {
    if (mode === 'page') {
      inpage.on = true;
      state.session = await pageSession(inpage.server);
      pageAdvance(state.t);
    } else {
      inpage.on = false;
      inpage.ch?.destroy(); inpage.ch = null; inpage.S = null;
      inpage.live?.ch?.destroy(); inpage.live = null;
      state.session = inpage.server;
    }
    if (state.mode !== 'live') { updatePlotData(); mapFaceColumns(); }
    message(inpage.on ? `computing in the page (libwinded ${inpage.rt.version}, WebAssembly): the live pipeline from the clip's poses` : '');
  } catch (err) {
    inpage.on = false;
    state.session = inpage.server;
    message(String(err.message || err), true);
  }
  sel.value = inpage.on ? 'page' : 'server';
  document.body.dataset.compute = inpage.on ? 'page' : 'server';
  lastDrawn = '';
}

// live mode, in page: the feed frame's joints through the page's own character
function pageLive(m) {
  const rt = inpage.rt;
  if (!rt) return m;
  let L = inpage.live;
  const joints = Array.isArray(m.joints_m) ? m.joints_m : null;
  const bones = m.skeleton && Array.isArray(m.skeleton.bones) ? m.skeleton.bones : (L && L.bones);
  try {
    if (joints && bones && (!L || L.bones.join() !== bones.join() || m.t_s <= L.t)) {
      L?.ch?.destroy();  // first frame, another skeleton or a restarted feed: a new character
      const options = inpage.S ? inpage.S.doc.options : {};
      L = inpage.live = { bones, t: -Infinity, ch: rt.createCharacter({ bones, rest: joints, mode: 'world', options }) };
    }
    if (!L) return m;
    const f = joints ? L.ch.pushWorld(joints, null, m.t_s) : L.ch.idle(m.t_s);
    L.t = m.t_s;
    const out = { ...m, server: { arkit: m.arkit, hr_bpm: m.hr_bpm, nhr: m.nhr, components: m.components },
      arkit: f.weights(), components: f.components, hr_bpm: f.hr_bpm, nhr: f.nhr, power_w_per_kg: f.power_w_per_kg,
      respiration_rate_bpm: f.respiration_rate_bpm, epoc_ml_kg: f.epoc_ml_kg, fatigue: f.fatigue, at_rest: f.at_rest };
    inpage.liveOut.push({ t_s: m.t_s, pose: !!joints, arkit: Array.from(f.arkit), components: Array.from(f.componentValues),
      hr_bpm: f.hr_bpm, nhr: f.nhr, power_w_per_kg: f.power_w_per_kg });
    if (inpage.liveOut.length > 20000) inpage.liveOut.splice(0, 10000);
    return out;
  } catch (err) {
    inpage.liveErrors++;
    if (inpage.liveErrors === 1) message(`in-page runtime: ${err.message} (showing the feed's values)`, true);
    return m;
  }
}

$('compute').addEventListener('change', (e) => setCompute(e.target.value));

// ------------------------------------------------------------------ live mode
//
// The page as a monitor of a running `winded live --out ws://HOST:PORT` (docs/live.md, "The
// JSON feed"): the head follows the streamed ARKit weights, the plots scroll over the last
// LIVE_WINDOW_S seconds of the streamed physiology and components, the body view draws the
// streamed skeleton when the feed carries it (`skeleton` + `joints_m`).  The page connects
// only to the address the user gave (`winded preview --live`, `?live=`, or the field), and
// reconnects with a bounded back-off when the feed goes away (a restarted `winded live`).

const LIVE_WINDOW_S = 60;
const LIVE_RETRY_MS = [250, 500, 1000, 2000];  // back-off between connection attempts, then 2 s
const LIVE_KEYS = ['power_w_per_kg', 'hr_bpm', 'nhr', 'respiration_rate_bpm', 'epoc_ml_kg',
  'mouth_stretch', 'mouth_open', 'eye_squint', 'brows'];
const LIVE_SERIES = [
  { key: 'power_w_per_kg', label: 'power', unit: 'W/kg', group: 'power' },
  { key: 'hr_bpm', label: 'HR', unit: 'bpm', group: 'heart' },
  { key: 'nhr', label: 'NHR', unit: '1', group: 'heart' },
  { key: 'respiration_rate_bpm', label: 'respiration', unit: 'breaths/min', group: 'breath' },
  { key: 'epoc_ml_kg', label: 'EPOC', unit: 'ml/kg', group: 'breath' },
  { key: 'mouth_stretch', label: 'mouth stretch', unit: '1', group: 'components' },
  { key: 'mouth_open', label: 'mouth open', unit: '1', group: 'components' },
  { key: 'eye_squint', label: 'eye squint', unit: '1', group: 'components' },
  { key: 'brows', label: 'brows', unit: '1', group: 'components' },
];

const live = {
  url: null, ws: null, state: 'off', frames: 0, framesThisConnection: 0, connects: 0, attempts: 0,
  sessions: 0, retry: null, lastMsgAt: 0, arrivals: [], rate: 0, last: null, tMax: -Infinity,
  buf: null, dirty: false, lastPlot: 0, lastStatus: 0, names: null, column: null, weights: null,
  skeleton: null, joints: null, bodyNote: '', malformed: 0, everConnected: false, reason: '',
  shown: null,  // the message whose weights the head shows (applied at an animation frame)
};

function emptyLiveBuffer() {
  const b = { t: [] };
  for (const k of LIVE_KEYS) b[k] = [];
  return b;
}

// Only ws:// and wss:// addresses with a host are accepted (no relative or page-derived URL).
function parseLiveUrl(text) {
  const raw = String(text || '').trim();
  let u;
  try { u = new URL(raw); } catch { throw new Error(`live feed ${JSON.stringify(raw)}: expected ws://HOST:PORT`); }
  if (u.protocol !== 'ws:' && u.protocol !== 'wss:') throw new Error(`live feed ${JSON.stringify(raw)}: expected ws://HOST:PORT (got ${u.protocol}//)`);
  if (!u.hostname) throw new Error(`live feed ${JSON.stringify(raw)}: no host`);
  if (u.username || u.password) throw new Error(`live feed ${JSON.stringify(raw)}: no user or password in the address`);
  return u.pathname === '/' && !u.search ? u.href.slice(0, -1) : u.href;  // ws://HOST:PORT as typed
}

function setLiveStatus(kind, reason) {
  live.state = kind;
  if (reason !== undefined) live.reason = reason;
  live.lastStatus = 0;  // redraw the line at the next frame
  showLiveStatus();
}

function showLiveStatus() {
  const el = $('live-status');
  el.hidden = live.state === 'off';
  el.dataset.state = live.state;
  el.dataset.frames = String(live.frames);
  el.dataset.connects = String(live.connects);
  el.dataset.rate = live.rate.toFixed(1);
  const since = live.lastMsgAt ? (performance.now() - live.lastMsgAt) / 1000 : Infinity;
  let text;
  if (live.state === 'connected') {
    text = live.framesThisConnection === 0 ? 'connected · waiting for frames'
      : `connected · ${live.frames} frames · ${live.rate.toFixed(0)}/s · t ${live.tMax.toFixed(1)} s` +
        (since > 2 ? ` · no frame for ${since.toFixed(0)} s` : '');
  } else if (live.state === 'connecting') text = 'connecting…';
  else if (live.state === 'reconnecting') text = `feed lost${live.reason ? ` (${live.reason})` : ''} · reconnecting (attempt ${live.attempts})… · ${live.frames} frames so far`;
  else if (live.state === 'error') text = live.reason;
  else text = '';
  el.textContent = live.state === 'off' ? '' : `live ${live.url || ''} · ${text}`;
  el.title = el.textContent;
}

function startLive(text) {
  stopLive(false);
  let url;
  try { url = parseLiveUrl(text); } catch (err) {
    live.url = String(text);
    enterLiveMode();
    setLiveStatus('error', `cannot connect: ${err.message}`);
    message(err.message, true);
    return false;
  }
  live.url = url;
  $('live-url').value = url;
  live.frames = 0; live.connects = 0; live.attempts = 0; live.sessions = 0; live.everConnected = false;
  live.buf = emptyLiveBuffer(); live.tMax = -Infinity; live.last = null; live.skeleton = null; live.joints = null; live.peak = null;
  if (state.mode === 'live') for (const p of plots) p.u.setData([[], ...p.keys.map(() => [])]);  // another feed
  enterLiveMode();
  $('live-connect').textContent = 'disconnect';
  liveConnect();
  return true;
}

function stopLive(leave = true) {
  clearTimeout(live.retry);
  live.retry = null;
  if (live.ws) { const ws = live.ws; live.ws = null; ws.onclose = ws.onerror = ws.onmessage = ws.onopen = null; ws.close(); }
  if (leave && state.mode === 'live') leaveLiveMode();
}

function liveConnect() {
  live.attempts++;
  setLiveStatus(live.everConnected ? 'reconnecting' : 'connecting');
  let ws;
  try { ws = new WebSocket(live.url); } catch (err) {
    setLiveStatus('error', `cannot connect: ${err.message}`);
    return;
  }
  live.ws = ws;
  let opened = false;
  ws.onopen = () => {
    opened = true;
    live.connects++;
    live.everConnected = true;
    live.attempts = 0;
    live.framesThisConnection = 0;
    live.arrivals.length = 0;
    setLiveStatus('connected', '');
  };
  ws.onmessage = (e) => onLiveMessage(e.data);
  ws.onclose = (e) => {
    if (live.ws !== ws) return;
    live.ws = null;
    const wait = LIVE_RETRY_MS[Math.min(live.attempts, LIVE_RETRY_MS.length - 1)];
    if (!opened && !live.everConnected) {
      // never reached: say so plainly (browsers do not tell why a WebSocket failed)
      setLiveStatus('error', `cannot connect to ${live.url} (is \`winded live --out ${live.url}\` running?) · retrying every ${(wait / 1000).toFixed(1)} s, attempt ${live.attempts}`);
    } else {
      setLiveStatus('reconnecting', opened ? (e.code === 1000 || e.code === 1001 ? 'feed closed' : `closed, code ${e.code}`) : 'not reachable');
    }
    live.retry = setTimeout(liveConnect, wait);
  };
}

function onLiveMessage(text) {
  let m;
  try { m = JSON.parse(text); } catch { live.malformed++; return; }
  if (!m || m.type !== 'frame' || typeof m.t_s !== 'number' || !m.arkit || !m.components) { live.malformed++; return; }
  if (inpage.on) m = pageLive(m);
  const now = performance.now();
  live.frames++;
  live.framesThisConnection++;
  live.lastMsgAt = now;
  live.arrivals.push(now);
  // a new live session (winded live restarted: its clock starts again): start the plots afresh
  if (m.t_s < live.tMax - 0.5) { live.buf = emptyLiveBuffer(); live.sessions++; live.peak = null; }
  const pk = live.peak || (live.peak = { hr: -Infinity, nhr: -Infinity, epoc: -Infinity, since: m.t_s });
  pk.hr = Math.max(pk.hr, m.hr_bpm); pk.nhr = Math.max(pk.nhr, m.nhr); if (Number.isFinite(m.epoc_ml_kg)) pk.epoc = Math.max(pk.epoc, m.epoc_ml_kg);
  live.tMax = m.t_s;
  live.last = m;
  const b = live.buf, c = m.components;
  b.t.push(m.t_s);
  b.power_w_per_kg.push(m.power_w_per_kg); b.hr_bpm.push(m.hr_bpm); b.nhr.push(m.nhr);
  b.respiration_rate_bpm.push(m.respiration_rate_bpm); b.epoc_ml_kg.push(m.epoc_ml_kg ?? null);
  b.mouth_stretch.push(c.mouth_stretch); b.mouth_open.push(c.mouth_open); b.eye_squint.push(c.eye_squint); b.brows.push(c.brows);
  // drop what scrolled out of the window (in chunks: shifting one value at a time is O(n))
  if (b.t.length > 512 && b.t[256] < m.t_s - LIVE_WINDOW_S) {
    let k = 0;
    while (k < b.t.length && b.t[k] < m.t_s - LIVE_WINDOW_S) k++;
    for (const key of Object.keys(b)) b[key].splice(0, k);
  }
  // ARKit weights by name -> the head's targets (mapped once per set of names)
  const names = Object.keys(m.arkit);
  if (!live.names || live.names.length !== names.length || live.names.some((n, i) => n !== names[i])) {
    live.names = names;
    const col = new Map(names.map((n, k) => [n.toLowerCase(), k]));
    live.column = face.targetNames.map((n) => col.has(n.toLowerCase()) ? col.get(n.toLowerCase()) : -1);
    live.weights = new Float32Array(names.length);
  }
  for (let k = 0; k < names.length; k++) { const v = m.arkit[names[k]]; live.weights[k] = Number.isFinite(v) ? v : 0; }
  if (m.skeleton && Array.isArray(m.skeleton.bones) && Array.isArray(m.skeleton.parents)) live.skeleton = { ...m.skeleton, built: false };
  if (Array.isArray(m.joints_m) && live.skeleton && m.joints_m.length === live.skeleton.bones.length * 3) live.joints = m.joints_m;
  live.dirty = true;
}

function enterLiveMode() {
  if (state.mode === 'live') return;
  state.mode = 'live';
  document.body.dataset.mode = 'live';
  setPlaying(false);
  plotCursor.hidden = true;
  buildLivePlots();
  layout();
  $('live-connect').textContent = 'disconnect';
  $('readout').textContent = '';
  $('clip-name').textContent = 'live feed';
  $('summary').textContent = 'waiting for frames';
  setStatus('ok', 'live');
  message('live mode: the character is the one winded live was started with; disconnect to go back to the session');
}

function leaveLiveMode() {
  state.mode = 'session';
  live.url = null;
  setLiveStatus('off', '');
  delete document.body.dataset.mode;
  $('body-note').hidden = true;
  plotCursor.hidden = false;
  buildPlots();
  layout();
  body.key = null;  // rebuild the clip's body
  $('live-connect').textContent = 'connect';
  const s = state.session;
  $('clip-name').textContent = s.doc.clips.map((c) => c.name).join(' → ');
  $('summary').textContent = `${s.duration.toFixed(1)} s · ` + summaryText(s.doc.summary);
  setStatus('ok', 'session');
  lastTransport = 0;
  viewsMoved++;
  message('');
}

function buildLivePlots() {
  for (const { g, el, series, opts, height } of plotPanels((g) => LIVE_SERIES.filter((x) => x.group === g.group), liveXRange, { spanGaps: false })) {
    const u = new uPlot(opts, [[], ...series.map(() => [])], el);
    plots.push({ u, el, keys: series.map((x) => x.key), height, group: g.group, live: true });
  }
}

// the plots scroll: x is the feed's session time, the window its last LIVE_WINDOW_S seconds
// (during the first minute the window fills from 0)
function liveXRange() {
  const t1 = Number.isFinite(live.tMax) ? live.tMax : 0;
  return [Math.max(0, t1 - LIVE_WINDOW_S), Math.max(t1, LIVE_WINDOW_S)];
}

function updateLivePlots() {
  const b = live.buf;
  if (!b || !b.t.length) return;
  const t1 = live.tMax, t0 = t1 - LIVE_WINDOW_S;
  let k = 0;
  while (k < b.t.length && b.t[k] < t0) k++;
  const x = b.t.slice(k);
  for (const p of plots) {
    p.u.setData([x, ...p.keys.map((key) => b[key].slice(k))]);  // x range: liveXRange
  }
}

function updateLiveFace() {
  if (!face.mesh || !live.weights) return;
  const w = face.mesh.morphTargetInfluences, W = live.weights;
  for (let k = 0; k < live.column.length; k++) { const c = live.column[k]; w[k] = c < 0 ? 0 : W[c]; }
  face.morph.apply();
  live.shown = live.last;
}

// the streamed skeleton when the feed carries one; otherwise the body view says why it is empty
function updateLiveBody() {
  const sk = live.skeleton;
  if (!sk || !live.joints) {
    const note = live.framesThisConnection || live.frames
      ? 'body: this feed carries no joint positions (a winded live older than the skeleton feed); the face and the curves are live'
      : 'body: waiting for the feed';
    if (live.bodyNote !== note) { live.bodyNote = note; $('body-note').textContent = note; }
    $('body-note').hidden = false;
    return false;
  }
  $('body-note').hidden = true;
  if (!sk.built) {
    const J = sk.bones.length;
    sk.clip = { name: 'live', joints: sk.bones, parents: sk.parents, end_site: new Array(J).fill(false), pos: Float32Array.from(live.joints), J, n: 1 };
    buildBody(sk.clip);
    body.followInit = false;
    sk.built = true;
  }
  body.pose.set(live.joints);
  drawPose(body.pose, {});
  return true;
}

function liveTick(now) {
  // frames per second of the feed over the last 2 s of arrivals
  const a = live.arrivals;
  while (a.length && a[0] < now - 2000) a.shift();
  live.rate = a.length > 1 ? (a.length - 1) * 1000 / Math.max(1, a[a.length - 1] - a[0]) : 0;
  if (live.dirty && now - live.lastPlot >= 200) { live.lastPlot = now; live.dirty = false; updateLivePlots(); }
  if (now - live.lastStatus >= 250) {
    live.lastStatus = now;
    showLiveStatus();
    const m = live.last;
    $('face-readout').textContent = m ? `HR ${m.hr_bpm.toFixed(0)} bpm  NHR ${m.nhr.toFixed(2)}\n${m.power_w_per_kg.toFixed(1)} W/kg  ${m.respiration_rate_bpm.toFixed(0)} br/min` : '';
    $('time').textContent = m ? `live ${m.t_s.toFixed(1)} s` : 'live';
    const pk = live.peak;
    if (pk) $('summary').textContent = `${(m.t_s - pk.since).toFixed(0)} s · peak HR ${pk.hr.toFixed(0)} bpm, NHR ${pk.nhr.toFixed(2)}` +
      (Number.isFinite(pk.epoc) ? `, EPOC ${pk.epoc.toFixed(1)} ml/kg` : '') + (m.at_rest ? ' · at rest (no pose)' : '');
  }
}

// the button disconnects while the field shows the feed's address, else connects to the field's
$('live-form').addEventListener('submit', (e) => {
  e.preventDefault();
  if (state.mode === 'live' && $('live-url').value.trim() === live.url) { stopLive(true); return; }
  startLive($('live-url').value);
});
$('live-url').addEventListener('input', () => {
  $('live-connect').textContent = state.mode === 'live' && $('live-url').value.trim() === live.url ? 'disconnect' : 'connect';
});

// ------------------------------------------------------------------ frame loop

let lastDrawn = '', viewsMoved = 0, drawn = 0;
bodyControls.addEventListener('change', () => { viewsMoved++; });
headControls.addEventListener('change', () => { viewsMoved++; });
let last = 0, frames = 0, windowStart = 0, goodWindows = 0, lastTransport = 0;
function frame(now) {
  if (!windowStart) { windowStart = last = now; }
  requestAnimationFrame(frame);
  const s = state.session;
  const dt = Math.min(0.1, (now - last) / 1000);
  last = now;
  if (state.playing) {
    state.t += dt * state.speed;
    if (state.t >= s.duration) {
      if (state.loop) state.t %= s.duration; else { state.t = s.duration; setPlaying(false); }
    }
  }
  const isLive = state.mode === 'live';
  if (!isLive && s.inPage) {
    pageAdvance(state.t);
    if (now - inpage.lastPlot >= 500) { inpage.lastPlot = now; updatePlotData(); }
  }
  const p0 = performance.now();
  let bodyShown = true;
  if (isLive) bodyShown = updateLiveBody();
  else if (state.body) updateBody(state.t);
  const p1 = performance.now();
  if (isLive) updateLiveFace(); else updateFace(state.t);
  const p2 = performance.now();
  if (isLive) liveTick(now);
  else {
    updateCursors(state.t);
    // text and the scrubber four times a second: each change re-rasters a part of the page
    if (now - lastTransport >= 250 && !hidden.has('ui')) { lastTransport = now; updateTransport(); }
  }
  const p3 = performance.now();
  // draw only when something moved (paused and untouched: the last frame stays on screen)
  const key = `${state.t}|${state.session.generation}|${state.renderScale}|${viewsMoved}|${state.body && state.body.key}|${isLive ? live.frames : -1}|${bodyShown}`;
  if (key !== lastDrawn) {
    lastDrawn = key;
    drawn++;
    const w = canvas.clientWidth, h = canvas.clientHeight, half = Math.floor(w / 2);
    renderer.setViewport(0, 0, half, h); renderer.setScissor(0, 0, half, h);
    if (!bodyShown) { renderer.setClearColor(0x2a2e36); renderer.clear(); }  // greyed, with #body-note over it
    else if (!hidden.has('body')) renderer.render(bodyScene, bodyCam);
    renderer.setViewport(half, 0, w - half, h); renderer.setScissor(half, 0, w - half, h);
    if (!hidden.has('head')) renderer.render(headScene, headCam);
  }
  const p4 = performance.now();
  const pr = state.prof; pr.body += p1 - p0; pr.face += p2 - p1; pr.ui += p3 - p2; pr.render += p4 - p3; pr.n++;
  frames++;
  if (now - windowStart >= 1000) {
    const fps = frames * 1000 / (now - windowStart);
    const drawnFps = drawn * 1000 / (now - windowStart);
    frames = 0; drawn = 0; windowStart = now;
    state.fpsHistory.push(fps);
    state.drawnHistory.push(drawnFps);
    if (state.fpsHistory.length > 600) { state.fpsHistory.shift(); state.drawnHistory.shift(); }
    const el = $('fps');
    el.dataset.fps = fps.toFixed(1);          // requestAnimationFrame callbacks per second
    el.dataset.drawn = drawnFps.toFixed(1);   // of which drew the 3D views
    el.dataset.scale = state.renderScale.toFixed(3);
    el.dataset.triangles = String(face.triangles);
    el.textContent = `${fps.toFixed(0)} fps` + (drawnFps < 1 ? ' · idle' : '') +
      (state.renderScale < maxScale ? ` · ${Math.round(100 * state.renderScale / maxScale)}%` : '') +
      (face.triangles < face.fullTriangles ? ` · ${Math.round(face.triangles / 1000)}k△` : '');
    if (drawnFps >= 1) adapt(fps);
  }
}

// Adaptive quality: below 57 fps one step down the ladder (LADDER), after 8 s at 59+ fps one
// step up.  ?scale=S and/or ?tris=N fix the quality instead.
let adaptHold = 2, level = 0;
async function applyLevel(i) {
  level = Math.max(0, Math.min(LADDER.length - 1, i));
  state.renderScale = (params.has('scale') ? Math.max(0.25, Math.min(2, +params.get('scale'))) : LADDER[level][0] * maxScale);
  await setHeadTriangles(fixedTris !== null ? fixedTris : LADDER[level][1]);
  layout();
}
function adapt(fps) {
  if (!adaptive) return;
  if (adaptHold > 0) { adaptHold--; return; }
  if (fps < 57 && level < LADDER.length - 1) {
    goodWindows = 0; adaptHold = 1; applyLevel(level + 1);
  } else if (fps >= 59) {
    if (++goodWindows >= 8 && level > 0) { goodWindows = 0; adaptHold = 1; applyLevel(level - 1); }
  } else goodWindows = 0;
}

// ------------------------------------------------------------------ start

async function start() {
  try {
    const [status, doc] = await Promise.all([
      fetch(api('status')).then((r) => r.json()),
      fetch(api('session')).then((r) => r.json()),
    ]);
    state.fields = status.fields;
    setupControls(status.fields);
    const s = ingest(doc);
    await applySession(s);
    showValues(s.character);
    await loadHead();
    mapFaceColumns();
    await applyLevel(0);
    layout();
    new ResizeObserver(layout).observe($('views'));
    setPlaying(state.playing);
    if (inpage.on) await setCompute('page');
    setStatus('ok', `ready (pipeline ${(doc.timing.compute_s * 1000).toFixed(0)} ms)`);
    // live mode only for an address the user gave: ?live=ws://... or `winded preview --live`
    const liveUrl = params.has('live') ? params.get('live') : status.live;
    if (liveUrl) startLive(liveUrl);
    document.body.dataset.ready = '1';
    requestAnimationFrame(frame);
  } catch (err) {
    setStatus('error', 'failed to start');
    message(String(err && err.stack || err), true);
    throw err;
  }
}

// the page's state for tests and tools (read-only use)
window.winded = {
  state,
  get session() { return state.session; },
  get time() { return state.t; },
  get mode() { return state.mode; },
  live: {
    get state() { return live.state; }, get url() { return live.url; }, get frames() { return live.frames; },
    get connects() { return live.connects; }, get rate() { return live.rate; }, get sessions() { return live.sessions; }, get malformed() { return live.malformed; },
    get last() { return live.last; }, get shown() { return live.shown; }, get skeleton() { return live.skeleton && { bones: live.skeleton.bones, parents: live.skeleton.parents }; },
    get joints() { return live.joints; }, xRange() { const x = plots[0] && plots[0].u.scales.x; return x ? [x.min, x.max] : null; }, get bodyShown() { return !$('body-note').hidden ? false : !!(live.skeleton && live.joints); },
    start: startLive, stop: () => stopLive(true),
  },
  setTime, setPlaying, setCompute,
  // the body view's joint positions at time t (flat x y z ...), with or without breathing
  bodyPose(t, breathing = true) {
    const was = state.breathing; state.breathing = breathing;
    try { updateBody(t); return Array.from(body.pose); } finally { state.breathing = was; }
  },
  breathAt,
  inPage: {
    get on() { return inpage.on; }, get computed() { return state.session && state.session.inPage ? state.session.computed : 0; },
    get version() { return inpage.rt && inpage.rt.version; }, get liveErrors() { return inpage.liveErrors; },
    liveOut(from = 0) { return inpage.liveOut.slice(from); },
    exact(key, i0, i1) {
      const s = state.session; if (!s || !s.inPage) return null;
      const a = s.exact[key], w = key === 'arkit' ? s.K : key === 'components' ? 4 : 1;
      return Array.from(a.subarray(i0 * w, i1 * w));
    },
    get arkitNames() { return inpage.rt && inpage.rt.arkitNames; },
  },
  headWeights() { return face.mesh ? Object.fromEntries(face.targetNames.map((n, k) => [n, face.mesh.morphTargetInfluences[k]])) : null; },
  plotSeries(key) { const s = state.session; return s && s.series[key] ? Array.from(s.series[key].data) : null; },
  plottedTime() { return plots[0] ? Array.from(plots[0].u.data[0]) : null; },
  plotted(key) { for (const p of plots) { const i = p.keys.indexOf(key); if (i >= 0) return Array.from(p.u.data[i + 1]); } return null; },
  arkitCurve(name) { const s = state.session; const k = s.arkitNames.indexOf(name); if (k < 0) return null; const out = new Array(s.F); for (let f = 0; f < s.F; f++) out[f] = s.arkit[f * s.K + k]; return out; },
  renderer,
};

start();
