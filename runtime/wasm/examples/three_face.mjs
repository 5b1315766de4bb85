// A glTF head with ARKit morph targets, animated in real time from a BVH clip by libwinded
// (WebAssembly): three.js plays the clip (BVHLoader + AnimationMixer), every display frame the
// humanoid joints' world positions go to the character, its 52 ARKit weights go to the head.
//
//   ?head=URL  a .glb/.gltf with ARKit-named morph targets (default: winded preview's head,
//              ../api/head.glb)     ?bvh=URL  the clip (or pick a file)     ?speed=S
//   ?step=S    fixed-step playback: each displayed frame advances the clip by S seconds whatever
//              the display's rate (recording a video frame by frame; a machine too slow for real
//              time, where wall-clock frames more than 0.5 s apart would be gaps: rests)
//
// Skeleton: BVH joints named like the CMU MotionBuilder / Mixamo convention (Hips, LeftUpLeg,
// LeftLeg, LeftFoot, Spine, Spine1, Neck, Head, LeftShoulder, LeftArm, LeftForeArm, LeftHand,
// optional "mixamorig:" prefix) are mapped to Unity's humanoid bones below; for another
// convention extend HUMANOID.  Units: the file unit (m, cm, inch, CMU's 1/0.45 inch, mm) whose
// standing height is nearest 1.7 m (the choice winded's BVH reader makes from the height).
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { BVHLoader } from 'three/addons/loaders/BVHLoader.js';
import { load } from 'winded-runtime';

const params = new URLSearchParams(location.search);
const HUMANOID = {  // BVH joint name (lower case, prefix stripped) -> Unity HumanBodyBones
  hips: 'Hips', spine: 'Spine', spine1: 'Chest', spine2: 'UpperChest', neck: 'Neck', head: 'Head',
  leftupleg: 'LeftUpperLeg', leftleg: 'LeftLowerLeg', leftfoot: 'LeftFoot', lefttoebase: 'LeftToes',
  rightupleg: 'RightUpperLeg', rightleg: 'RightLowerLeg', rightfoot: 'RightFoot', righttoebase: 'RightToes',
  leftshoulder: 'LeftShoulder', leftarm: 'LeftUpperArm', leftforearm: 'LeftLowerArm', lefthand: 'LeftHand',
  rightshoulder: 'RightShoulder', rightarm: 'RightUpperArm', rightforearm: 'RightLowerArm', righthand: 'RightHand',
};
const UNITS_M = [1, 0.01, 0.0254, 0.0254 / 0.45, 0.001];  // m, cm, inch, CMU, mm per file unit
const LOG_MAX = 3000;  // pushed poses kept for tests and tools (window.example)

const hud = document.getElementById('hud');
const canvas = document.getElementById('gl');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x15191f);
const camera = new THREE.PerspectiveCamera(30, 1, 0.01, 100);
scene.add(new THREE.HemisphereLight(0xfff4ea, 0x30343c, 1.4));
const sun = new THREE.DirectionalLight(0xffffff, 2.0);
sun.position.set(0.6, 0.8, 1.0);
scene.add(sun);

const ex = window.example = { frames: 0, fps: 0, log: [], bones: null, bvhJoints: null, unit_m: null, ready: false,
  error: null, last: null, head: null };

function resize() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(1, h);
  camera.updateProjectionMatrix();
}

async function loadHead(url) {
  const gltf = await new GLTFLoader().loadAsync(url);
  let mesh = null;
  gltf.scene.traverse((o) => { if (!mesh && o.isMesh && o.morphTargetDictionary) mesh = o; });
  if (!mesh) throw new Error(`${url}: no mesh with morph targets`);
  scene.add(gltf.scene);
  const box = new THREE.Box3().setFromObject(gltf.scene), c = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3()).length();
  camera.position.set(c.x + size * 0.55, c.y + size * 0.1, c.z + size * 1.9);
  camera.lookAt(c.x + size * 0.35, c.y, c.z);
  return mesh;
}

function humanoid(skeleton, rt) {
  // the mapped bones in the library's order (strictly increasing ids)
  const found = [];
  for (const b of skeleton.bones) {
    const key = b.name.replace(/^.*:/, '').toLowerCase();
    const unity = HUMANOID[key];
    if (unity && !found.some((f) => f.unity === unity)) found.push({ unity, bone: b, id: rt.boneId(unity) });
  }
  found.sort((a, b) => a.id - b.id);
  return found;
}

function jointPositions(map, unit, out) {
  const v = new THREE.Vector3();
  map.forEach((m, i) => { m.bone.getWorldPosition(v); out[3 * i] = v.x * unit; out[3 * i + 1] = v.y * unit; out[3 * i + 2] = v.z * unit; });
  return out;
}

async function start(bvhText) {
  const rt = await load();
  const head = ex.head = await loadHead(params.get('head') || '../api/head.glb');
  const bvh = new BVHLoader().parse(bvhText);
  const root = bvh.skeleton.bones[0];
  const group = new THREE.Group();
  group.add(root);
  scene.add(group);
  group.visible = false;  // the skeleton drives; the head is what is shown
  const mixer = new THREE.AnimationMixer(root);
  mixer.clipAction(bvh.clip).play();
  mixer.setTime(0);
  group.updateMatrixWorld(true);
  const map = humanoid(bvh.skeleton, rt);
  ex.bones = map.map((m) => m.unity);
  ex.bvhJoints = map.map((m) => m.bone.name);
  // the unit: standing height (top of the head to the lowest foot joint) nearest 1.7 m
  const raw = jointPositions(map, 1, new Float64Array(3 * map.length));
  let lo = Infinity, hi = -Infinity;
  for (let i = 0; i < map.length; i++) { lo = Math.min(lo, raw[3 * i + 1]); hi = Math.max(hi, raw[3 * i + 1]); }
  const unit = ex.unit_m = UNITS_M.reduce((a, u) => (Math.abs(Math.log((hi - lo) * u / 1.7)) < Math.abs(Math.log((hi - lo) * a / 1.7)) ? u : a));
  const pos = jointPositions(map, unit, new Float64Array(3 * map.length));
  const ch = rt.createCharacter({ bones: ex.bones, rest: pos, mode: 'world', options: { age_years: 30, training_level: 4, seed: 1 } });
  // head target -> ARKit index (spelling-insensitive), once
  const cols = ex.columns = Object.entries(head.morphTargetDictionary).map(([name, k]) => [k, rt.arkitIndex(name)]).filter(([, i]) => i >= 0);
  const speed = Number(params.get('speed') || 1), step_s = Number(params.get('step') || 0), duration = bvh.clip.duration;
  let t0 = null, tLast = -1, fpsFrames = 0, fpsStart = 0;
  ex.ready = true;
  function frame(now) {
    requestAnimationFrame(frame);
    if (t0 === null) { t0 = now; fpsStart = now; }
    // session time: keeps increasing over the loops
    const t = step_s > 0 ? ex.frames * step_s : (now - t0) / 1000 * speed;
    if (t - tLast < 1e-3) return;
    tLast = t;
    mixer.setTime(t % duration);
    group.updateMatrixWorld(true);
    jointPositions(map, unit, pos);
    const f = ch.pushWorld(pos, null, t);
    for (const [k, i] of cols) head.morphTargetInfluences[k] = f.arkit[i];
    ex.frames++;
    ex.last = { t_s: t, arkit: Array.from(f.arkit), hr_bpm: f.hr_bpm, nhr: f.nhr };
    if (ex.log.length < LOG_MAX) ex.log.push({ t_s: t, pos: Array.from(pos), arkit: Array.from(f.arkit), hr_bpm: f.hr_bpm });
    renderer.render(scene, camera);
    fpsFrames++;
    if (now - fpsStart >= 1000) { ex.fps = fpsFrames * 1000 / (now - fpsStart); fpsFrames = 0; fpsStart = now; }
    hud.textContent = `libwinded ${rt.version} (WebAssembly) · ${ex.fps.toFixed(0)} fps\n` +
      `t ${t.toFixed(1)} s · HR ${f.hr_bpm.toFixed(0)} bpm · NHR ${f.nhr.toFixed(2)} · ${f.power_w_per_kg.toFixed(1)} W/kg\n` +
      `jawOpen ${f.weight('jawOpen').toFixed(2)} · mouthStretch ${((f.weight('mouthStretchLeft') + f.weight('mouthStretchRight')) / 2).toFixed(2)} · ${map.length} bones, unit ${unit.toPrecision(3)} m`;
  }
  requestAnimationFrame(frame);
}

async function main() {
  resize();
  new ResizeObserver(resize).observe(canvas);
  const url = params.get('bvh');
  const go = (text) => start(text).catch((err) => { ex.error = String(err.message || err); hud.textContent = ex.error; console.error(err); });
  document.getElementById('file').addEventListener('change', async (e) => { const f = e.target.files[0]; if (f) go(await f.text()); });
  if (url) go(await (await fetch(url)).text());
  else hud.textContent = 'pick a BVH clip (or ?bvh=URL)';
}
main();
