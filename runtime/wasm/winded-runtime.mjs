// libwinded in the browser and in Node: winded's live pipeline (pose -> body -> mechanics ->
// heart -> face -> 52 ARKit weights) compiled to WebAssembly (runtime/wasm/build.sh), behind a
// small JavaScript API.  No bundler, no dependency: an ES module and its .wasm next to it.
//
//   import { load } from "./winded-runtime.mjs";
//   const rt = await load();                       // fetches ./winded-runtime.wasm (SIMD128; -nosimd without)
//   const ch = rt.createCharacter({ bones: ["Hips", "Spine", ...], rest, mode: "world",
//                                   options: { age_years: 35, training_level: 4 } });
//   const f = ch.pushWorld(positions, rotations, t_s);   // every frame
//   f.weight("jawOpen"); f.hr_bpm; f.nhr; f.components.mouth_open;
//
// Types: winded-runtime.d.mts.  Reference: docs/runtime.md ("JavaScript").  The C API
// (runtime/include/winded.h) underneath: units metres/seconds/kg, Y up, quaternions x y z w.
// Option names are the C/Python ones (age_years, load_back_kg, ...): they carry the units.

const WASM_URL = "./winded-runtime.wasm", WASM_NOSIMD_URL = "./winded-runtime-nosimd.wasm";
// the smallest module that uses SIMD128: () -> v128 { i8x16.popcnt(i8x16.splat(i32.const 0)) };
// engines without SIMD128 (Safari before 16.4) refuse it
const SIMD_PROBE = new Uint8Array([0, 97, 115, 109, 1, 0, 0, 0, 1, 5, 1, 96, 0, 1, 123, 3, 2, 1, 0, 10, 10, 1, 8, 0,
  65, 0, 253, 15, 253, 98, 11]);

/** Whether this engine runs WebAssembly SIMD128 (load() then fetches winded-runtime.wasm, else
 * winded-runtime-nosimd.wasm: the same library, its lane loops scalar). */
export function simdSupported() {
  return WebAssembly.validate(SIMD_PROBE);
}
const N_BONES = 55, N_COMPONENTS = 4, N_ARKIT = 52, N_FACS = 17;
export const COMPONENTS = Object.freeze(["mouth_stretch", "mouth_open", "eye_squint", "brows"]);
const SEX = { unspecified: 0, female: 1, male: 2 };
const HEART = { improved: 0, paper: 1 };
const MODE = { local: 0, world: 1 };
// order of wdw_layout() (runtime/wasm/wd_wasm.c)
const OPTION_FIELDS = ["age_years", "sex", "height_m", "height_given", "mass_kg", "training_level", "hr_rest_bpm",
  "hr_max_bpm", "vo2max_ml_kg_min", "expressiveness", "load_left_kg", "load_right_kg", "load_back_kg", "heart_model",
  "seed", "gap_s"];
const INT_OPTIONS = new Set(["sex", "height_given", "heart_model"]);
const FRAME_FIELDS = ["t_s", "components", "arkit", "breath_puff", "gulp", "breath_cycle", "nhr", "hr_bpm",
  "vo2_ml_kg_min", "respiration_rate_bpm", "fatigue", "epoc_ml_kg", "energy_kcal", "power_w_per_kg", "power_w",
  "work_j", "at_rest", "fired"];
const SCALAR_FRAME = FRAME_FIELDS.filter((k) => !["components", "arkit", "at_rest", "fired", "t_s"].includes(k));
const INFO_FIELDS = ["n_bones", "n_segments", "stature_estimate_m", "scale", "body_mass_kg", "displaced_mass_kg",
  "frames", "gaps", "rejected_frames", "in_gap", "t_last_s", "bytes"];
const INT_INFO = new Set(["n_bones", "n_segments", "frames", "gaps", "rejected_frames", "in_gap", "bytes"]);

/** An error of the library (code: 1 argument, 2 input, 3 format, 4 state), its message from C. */
export class WindedError extends Error {
  constructor(message, code) { super(message); this.name = "WindedError"; this.code = code; }
}

/** ARKit spelling-insensitive key, as winded's Python side matches blend shapes
 * (src/winded/export/blender.py, _norm): 'browDown_L', 'BrowDownLeft', 'brow_down.l' -> 'browdownleft'. */
export function normalizeName(name) {
  let s = String(name).split(":").pop();
  if (/([._\s-]l|left)$/i.test(s)) s = s.replace(/[._\s-]?(l|left)$/i, "Left");
  if (/([._\s-]r|right)$/i.test(s)) s = s.replace(/[._\s-]?(r|right)$/i, "Right");
  return s.toLowerCase().replace(/[^a-z0-9]/g, "");
}

/**
 * Load the module.  source: a URL (default: winded-runtime.wasm next to this file, or
 * winded-runtime-nosimd.wasm where simdSupported() is false), the .wasm bytes (ArrayBuffer /
 * typed array), or a compiled WebAssembly.Module.  rt.simd says which build it is.
 * @returns {Promise<Runtime>}
 */
export async function load(source) {
  let module;
  if (source instanceof WebAssembly.Module) module = source;
  else if (source instanceof ArrayBuffer || ArrayBuffer.isView(source)) module = await WebAssembly.compile(source);
  else {
    const url = source === undefined ? new URL(simdSupported() ? WASM_URL : WASM_NOSIMD_URL, import.meta.url)
      : new URL(String(source), import.meta.url);
    if (url.protocol === "file:") {  // Node: fetch() has no file: URLs
      const { readFile } = await import("node:fs/promises");
      module = await WebAssembly.compile(await readFile(url));
    } else {
      const resp = await fetch(url);
      if (!resp.ok) throw new WindedError(`winded-runtime: ${url}: HTTP ${resp.status}`, 2);
      module = await WebAssembly.compile(await resp.arrayBuffer());
    }
  }
  // wasi-libc's stdio is linked (vsnprintf formats the error messages) but never writes a file:
  // every WASI import is a stub answering ENOSYS (52)
  const imports = {};
  for (const imp of WebAssembly.Module.imports(module)) {
    if (imp.kind !== "function") continue;
    (imports[imp.module] ||= {})[imp.name] = () => 52;
  }
  const instance = await WebAssembly.instantiate(module, imports);
  return new Runtime(instance);
}

const registry = typeof FinalizationRegistry === "function"
  ? new FinalizationRegistry(({ rt, free }) => { try { free(); } catch { /* the runtime went first */ } void rt; })
  : null;

/** The loaded library: names, layout, factories.  One Runtime may hold many characters. */
export class Runtime {
  constructor(instance) {
    const x = instance.exports;
    this._x = x;
    x._initialize?.();
    this._mem = x.memory;
    /** true for the SIMD128 build (winded-runtime.wasm), false for winded-runtime-nosimd.wasm */
    this.simd = x.wdw_simd ? x.wdw_simd() === 1 : false;
    this._buf = null;
    const lp = x.wdw_layout(), ln = x.wdw_layout_count();
    const L = Array.from(new Int32Array(this._mem.buffer, lp, ln));
    let k = 0;
    const take = (fields) => { const size = L[k++]; const off = {}; for (const f of fields) off[f] = L[k++]; return { size, off }; };
    this._opt = take(OPTION_FIELDS);
    this._frm = take(FRAME_FIELDS);
    this._inf = take(INFO_FIELDS);
    this.version = this._str(x.winded_version());
    /** Unity HumanBodyBones order (winded's canonical bones), id = index. */
    this.boneNames = Array.from({ length: N_BONES }, (_, i) => this._str(x.winded_bone_name(i)));
    this.boneParents = Array.from({ length: N_BONES }, (_, i) => x.winded_bone_parent(i));
    /** The 52 ARKit blend shapes in Apple's order (the order of Frame.arkit). */
    this.arkitNames = Array.from({ length: N_ARKIT }, (_, i) => this._str(x.winded_arkit_name(i)));
    this.facsNames = Array.from({ length: N_FACS }, (_, i) => this._str(x.winded_facs_name(i)));
    this._arkitIndex = new Map(this.arkitNames.map((n, i) => [normalizeName(n), i]));
    this._err = this._alloc(256);
    this._scratchFrame = this._alloc(this._frm.size);
    this._facsOut = this._alloc(8 * N_FACS);
  }

  // ---- memory (views are rebuilt when malloc grew the memory: the old buffer is detached)
  get _u8() { this._views(); return this._u8v; }
  get _f64() { this._views(); return this._f64v; }
  get _i32() { this._views(); return this._i32v; }
  _views() {
    if (this._buf !== this._mem.buffer) {
      this._buf = this._mem.buffer;
      this._u8v = new Uint8Array(this._buf);
      this._f64v = new Float64Array(this._buf);
      this._i32v = new Int32Array(this._buf);
      this._dv = new DataView(this._buf);
    }
  }
  _alloc(bytes) {
    const p = this._x.wdw_malloc(Math.max(8, bytes));
    if (!p) throw new WindedError(`winded-runtime: out of memory (${bytes} bytes)`, 1);
    return p;
  }
  _free(p) { if (p) this._x.wdw_free(p); }
  _str(p) {
    if (!p) return null;
    const u8 = this._u8;
    let e = p;
    while (u8[e]) e++;
    return new TextDecoder().decode(u8.subarray(p, e));
  }
  _cstr(s) {
    const b = new TextEncoder().encode(String(s));
    const p = this._alloc(b.length + 1);
    this._u8.set(b, p);
    this._u8[p + b.length] = 0;
    return p;
  }
  _put(ptr, values, n, what) {
    // values: a typed array or an array of numbers or of rows ([[x, y, z], ...])
    const flat = ArrayBuffer.isView(values) ? values : (Array.isArray(values[0]) ? values.flat() : values);
    if (flat.length !== n) throw new WindedError(`${what}: expected ${n} numbers, got ${flat.length}`, 1);
    this._f64.set(flat, ptr / 8);
  }
  _check(rc, errorOf, handle) {
    if (rc) throw new WindedError(this._str(errorOf(handle)) || `winded error ${rc}`, rc);
  }

  /** Bone id of a Unity HumanBodyBones name (case-insensitive), -1 if unknown. */
  boneId(name) {
    const p = this._cstr(name);
    try { return this._x.winded_bone_id(p); } finally { this._free(p); }
  }
  /** Index of an ARKit name in Frame.arkit (spelling-insensitive, normalizeName), -1 if none. */
  arkitIndex(name) { const i = this._arkitIndex.get(normalizeName(name)); return i === undefined ? -1 : i; }

  _options(ptr, o = {}) {
    this._x.winded_options_init(ptr);
    const { off } = this._opt;
    this._views();
    const dv = this._dv;
    const given = { ...o };
    if (given.height_m !== undefined && given.height_given === undefined) given.height_given = 1;
    for (const [k, v0] of Object.entries(given)) {
      if (!(k in off)) throw new WindedError(`options: unknown option ${k} (expected one of ${OPTION_FIELDS.join(", ")})`, 1);
      if (v0 === undefined) continue;
      let v = v0 === null ? NaN : v0;
      if (k === "sex" && typeof v === "string") v = SEX[v] ?? -1;
      if (k === "heart_model" && typeof v === "string") v = HEART[v] ?? -1;
      if (k === "expressiveness") {
        const e = Array.from(v);
        if (e.length !== 4) throw new WindedError(`options: expressiveness needs 4 values (mouth_stretch, mouth_open, eye_squint, brows), got ${e.length}`, 1);
        e.forEach((x, i) => dv.setFloat64(ptr + off[k] + 8 * i, Number(x), true));
      } else if (k === "seed") dv.setBigUint64(ptr + off[k], BigInt.asUintN(64, BigInt(v)), true);
      else if (INT_OPTIONS.has(k)) dv.setInt32(ptr + off[k], typeof v === "boolean" ? Number(v) : v | 0, true);
      else dv.setFloat64(ptr + off[k], Number(v), true);
    }
  }
  _frame(ptr) { return new Frame(this, ptr); }

  _skeleton(bones, rest, mode) {
    const ids = bones.map((b) => (typeof b === "number" ? b : this.boneId(b)));
    const bad = ids.findIndex((id) => id < 0);
    if (bad >= 0) throw new WindedError(`bones: ${bones[bad]} is not a Unity HumanBodyBones name`, 1);
    const m = MODE[mode] ?? mode;
    const n = ids.length;
    const idp = this._alloc(4 * n), restp = this._alloc(24 * n);
    this._i32.set(ids, idp / 4);
    this._put(restp, rest, 3 * n, "rest");
    return { ids, n, m, idp, restp };
  }

  /**
   * A character for one streamed skeleton.
   * @param {{bones: (string|number)[], rest: ArrayLike<number>|number[][], mode?: "local"|"world",
   *          options?: object, faceModel?: FaceModel}} spec
   */
  createCharacter({ bones, rest, mode = "local", options = {}, faceModel = null }) {
    const sk = this._skeleton(bones, rest, mode);
    const optp = this._alloc(this._opt.size), outp = this._alloc(4);
    try {
      this._options(optp, options);
      const rc = this._x.winded_character_create(optp, sk.n, sk.idp, sk.restp, sk.m, faceModel ? faceModel._h : 0,
        outp, this._err, 256);
      if (rc) throw new WindedError(this._str(this._err), rc);
      return new Character(this, this._i32[outp / 4], sk, faceModel);
    } finally { [sk.idp, sk.restp, optp, outp].forEach((p) => this._free(p)); }
  }

  /**
   * count characters on one skeleton layout (world poses), stepped by one call.
   * options: one object for all, or an array of count objects (e.g. different seeds).
   */
  createCrowd({ count, bones, rest, options = {}, mode = "world" }) {
    const sk = this._skeleton(bones, rest, mode);
    const opts = Array.isArray(options) ? options : Array.from({ length: count }, () => options);
    if (opts.length !== count) throw new WindedError(`crowd: ${opts.length} options for ${count} characters`, 1);
    const S = this._opt.size, optp = this._alloc(S * count), outp = this._alloc(4);
    try {
      opts.forEach((o, i) => this._options(optp + S * i, o));
      const rc = this._x.winded_crowd_create(count, optp, sk.n, sk.idp, sk.restp, sk.m, outp, this._err, 256);
      if (rc) throw new WindedError(this._str(this._err), rc);
      return new Crowd(this, this._i32[outp / 4], count, sk);
    } finally { [sk.idp, sk.restp, optp, outp].forEach((p) => this._free(p)); }
  }

  /** The face stage alone (hosts that compute effort themselves). */
  createFace({ options = {}, bodyMassKg, displacedMassKg, dtNominalS = 1 / 60, faceModel = null }) {
    const optp = this._alloc(this._opt.size), outp = this._alloc(4);
    try {
      this._options(optp, options);
      const rc = this._x.winded_face_create(optp, bodyMassKg, displacedMassKg, dtNominalS, faceModel ? faceModel._h : 0,
        outp, this._err, 256);
      if (rc) throw new WindedError(this._str(this._err), rc);
      return new Face(this, this._i32[outp / 4], faceModel);
    } finally { this._free(optp); this._free(outp); }
  }

  /** The physiology step alone. */
  createHeart({ options = {} } = {}) {
    const optp = this._alloc(this._opt.size), outp = this._alloc(4);
    try {
      this._options(optp, options);
      const rc = this._x.winded_heart_create(optp, outp, this._err, 256);
      if (rc) throw new WindedError(this._str(this._err), rc);
      return new Heart(this, this._i32[outp / 4]);
    } finally { this._free(optp); this._free(outp); }
  }

  /** A learned face model (the flat format of `python3 -m winded.native face-model`); the bytes are copied. */
  loadFaceModel(bytes) {
    const b = bytes instanceof ArrayBuffer ? new Uint8Array(bytes) : new Uint8Array(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    const p = this._alloc(b.length), outp = this._alloc(4);
    try {
      this._u8.set(b, p);
      const rc = this._x.winded_face_model_load(p, b.length, outp, this._err, 256);
      if (rc) throw new WindedError(`face model: ${this._str(this._err)}`, rc);
      return new FaceModel(this, this._i32[outp / 4]);
    } finally { this._free(p); this._free(outp); }
  }

  /** FACS intensities of a frame (components, breath_puff, gulp, breath_cycle), by facsNames. */
  facs(frame) {
    const { off } = this._frm, p = this._scratchFrame, f = this._f64;
    f.set(frame.componentValues ?? frame.components, (p + off.components) / 8);
    f[(p + off.breath_puff) / 8] = frame.breath_puff;
    f[(p + off.gulp) / 8] = frame.gulp;
    f[(p + off.breath_cycle) / 8] = frame.breath_cycle;
    this._check(this._x.winded_facs(p, this._facsOut, N_FACS), () => 0, 0);
    const out = this._f64.slice(this._facsOut / 8, this._facsOut / 8 + N_FACS);
    return Object.fromEntries(this.facsNames.map((n, i) => [n, out[i]]));
  }
}

/** One output frame, copied out of the module's memory (safe to keep). */
export class Frame {
  constructor(rt, ptr) {
    const { off } = rt._frm, f = rt._f64, i32 = rt._i32;
    this._rt = rt;
    this.t_s = f[(ptr + off.t_s) / 8];
    /** 4 values: mouth_stretch, mouth_open, eye_squint (0..1), brows (-1..1, + lowered) */
    this.componentValues = f.slice((ptr + off.components) / 8, (ptr + off.components) / 8 + N_COMPONENTS);
    /** 52 ARKit weights 0..1 in Runtime.arkitNames order */
    this.arkit = f.slice((ptr + off.arkit) / 8, (ptr + off.arkit) / 8 + N_ARKIT);
    for (const k of SCALAR_FRAME) this[k] = f[(ptr + off[k]) / 8];
    this.at_rest = i32[(ptr + off.at_rest) / 4] !== 0;
    /** bit 0: a breath puff started this frame, bit 1: a gulp */
    this.fired = i32[(ptr + off.fired) / 4];
  }
  /** {mouth_stretch, mouth_open, eye_squint, brows} */
  get components() { return Object.fromEntries(COMPONENTS.map((c, i) => [c, this.componentValues[i]])); }
  /** An ARKit weight by name (spelling-insensitive: "jawOpen", "JawOpen", "jaw_open"); undefined if not ARKit. */
  weight(name) { const i = this._rt.arkitIndex(name); return i < 0 ? undefined : this.arkit[i]; }
  /** {jawOpen: 0.12, ...}: the 52 ARKit weights by Apple's names. */
  weights() { return Object.fromEntries(this._rt.arkitNames.map((n, i) => [n, this.arkit[i]])); }
  /** FACS action-unit intensities by name. */
  facs() { return this._rt.facs(this); }
}

class Handle {
  constructor(rt, h, destroyFn, errorFn, extra = []) {
    this._rt = rt;
    this._h = h;
    this._errorFn = errorFn;
    this._owned = extra;
    const x = rt._x;
    this._release = () => { x[destroyFn](h); extra.forEach((p) => x.wdw_free(p)); };
    registry?.register(this, { rt, free: this._release }, this);
  }
  _alive() { if (!this._h) throw new WindedError("this handle was destroyed", 4); }
  _check(rc) { if (rc) throw new WindedError(this._rt._str(this._rt._x[this._errorFn](this._h)) || `winded error ${rc}`, rc); }
  /** Free the handle now (otherwise when it is garbage-collected). */
  destroy() {
    if (!this._h) return;
    registry?.unregister(this);
    this._release();
    this._h = 0;
  }
}

/** A character: push a pose per frame, read a Frame. */
export class Character extends Handle {
  constructor(rt, h, sk, faceModel) {
    const n = sk.n;
    const bufs = { pos: rt._alloc(24 * n), rot: rt._alloc(32 * n), rp: rt._alloc(24), rr: rt._alloc(32),
      out: rt._alloc(rt._frm.size), joints: rt._alloc(24 * n), info: rt._alloc(rt._inf.size), ex: rt._alloc(32) };
    super(rt, h, "winded_character_destroy", "winded_character_error", Object.values(bufs));
    this._b = bufs;
    this.faceModel = faceModel;  // kept alive while the character uses it
    /** bone ids in the frames' order */
    this.bones = sk.ids;
    this.nBones = n;
    this.mode = sk.m === 0 ? "local" : "world";
  }
  _gap(gap) { return gap === undefined || gap === null ? -1 : (gap ? 1 : 0); }
  /**
   * POSE_LOCAL: localPos (n x 3, or null = rest offsets; NaN rows = rest offset), localRot
   * (n x 4, x y z w), rootPos (3) / rootRot (4) of the model root (null = identity).
   * gap: undefined = by time (> gap_s), true = the stream paused before this frame.
   */
  pushLocal(localPos, localRot, rootPos, rootRot, t_s, gap) {
    this._alive();
    const rt = this._rt, b = this._b, n = this.nBones;
    if (localPos) rt._put(b.pos, localPos, 3 * n, "local positions");
    rt._put(b.rot, localRot, 4 * n, "local rotations");
    if (rootPos) rt._put(b.rp, rootPos, 3, "root position");
    if (rootRot) rt._put(b.rr, rootRot, 4, "root rotation");
    this._check(rt._x.winded_character_push_local(this._h, localPos ? b.pos : 0, b.rot, rootPos ? b.rp : 0,
      rootRot ? b.rr : 0, t_s, this._gap(gap), b.out));
    return rt._frame(b.out);
  }
  /** POSE_WORLD: world positions (n x 3, m), rotations (n x 4 or null: the bones' swing). */
  pushWorld(pos, rot, t_s, gap) {
    this._alive();
    const rt = this._rt, b = this._b, n = this.nBones;
    rt._put(b.pos, pos, 3 * n, "positions");
    if (rot) rt._put(b.rot, rot, 4 * n, "rotations");
    this._check(rt._x.winded_character_push_world(this._h, b.pos, rot ? b.rot : 0, t_s, this._gap(gap), b.out));
    return rt._frame(b.out);
  }
  /** No frame: advance to t_s at rest (call it while the stream is silent). */
  idle(t_s) {
    this._alive();
    this._check(this._rt._x.winded_character_idle(this._h, t_s, this._b.out));
    return this._rt._frame(this._b.out);
  }
  /** World positions (n x 3, m, after the height rescale) of the last pushed pose. */
  joints() {
    this._alive();
    const n = 3 * this.nBones;
    this._check(this._rt._x.winded_character_joints(this._h, this._b.joints, n));
    return this._rt._f64.slice(this._b.joints / 8, this._b.joints / 8 + n);
  }
  /** [mouth_stretch, mouth_open, eye_squint, brows], 0-5 each. */
  setExpressiveness(values) {
    this._alive();
    this._rt._put(this._b.ex, Array.from(values), 4, "expressiveness");
    this._check(this._rt._x.winded_character_set_expressiveness(this._h, this._b.ex));
  }
  setLoads(leftKg = 0, rightKg = 0, backKg = 0) { this._alive(); this._check(this._rt._x.winded_character_set_loads(this._h, leftKg, rightKg, backKg)); }
  /** A measured heart rate (bpm) replaces the model's; null = back to the model. */
  setMeasuredHr(hrBpm) { this._alive(); this._check(this._rt._x.winded_character_set_measured_hr(this._h, hrBpm ?? NaN)); }
  /** An NHR target 0..1 pulling the model with time constant tauS; null = none. */
  setNhrTarget(nhr, tauS = 5) { this._alive(); this._check(this._rt._x.winded_character_set_nhr_target(this._h, nhr ?? NaN, tauS)); }
  info() {
    this._alive();
    const rt = this._rt, p = this._b.info, { off } = rt._inf;
    this._check(rt._x.winded_character_info(this._h, p));
    const out = {};
    for (const k of INFO_FIELDS) out[k] = INT_INFO.has(k) ? rt._i32[(p + off[k]) / 4] : rt._f64[(p + off[k]) / 8];
    return out;
  }
}

/** A crowd: count characters stepped by one call; outputs as flat arrays. */
export class Crowd extends Handle {
  constructor(rt, h, count, sk) {
    const n = sk.n;
    const bufs = { pos: rt._alloc(24 * n * count), rot: rt._alloc(32 * n * count), out: rt._alloc(rt._frm.size * count) };
    super(rt, h, "winded_crowd_destroy", "winded_crowd_error", Object.values(bufs));
    this._b = bufs;
    this.count = count;
    this.bones = sk.ids;
    this.nBones = n;
    /** count x 52 ARKit weights of the last step (member-major), refreshed by pushWorld */
    this.arkit = new Float64Array(count * N_ARKIT);
    /** count heart rates (bpm) and NHR of the last step */
    this.hr_bpm = new Float64Array(count);
    this.nhr = new Float64Array(count);
  }
  /** Writable views of the pose input (count x n x 3 positions, count x n x 4 rotations) in
   * the module's memory: fill them and call pushWorldInPlace (no copy).  Take them again after
   * creating anything else (a grown memory detaches old views). */
  inputViews() {
    const f = this._rt._f64, n = this.nBones * this.count;
    return { positions: f.subarray(this._b.pos / 8, this._b.pos / 8 + 3 * n),
      rotations: f.subarray(this._b.rot / 8, this._b.rot / 8 + 4 * n) };
  }
  /** World poses of every member (count x n x 3; rotations count x n x 4 or null). */
  pushWorld(pos, rot, t_s) {
    this._alive();
    const rt = this._rt, b = this._b, n = this.nBones * this.count;
    rt._put(b.pos, pos, 3 * n, "crowd positions");
    if (rot) rt._put(b.rot, rot, 4 * n, "crowd rotations");
    return this.pushWorldInPlace(t_s, !!rot);
  }
  /** Step with the poses written into inputViews(); withRotations false = swing from positions. */
  pushWorldInPlace(t_s, withRotations = true) {
    this._alive();
    const rt = this._rt, b = this._b;
    this._check(rt._x.winded_crowd_push_world(this._h, b.pos, withRotations ? b.rot : 0, t_s, b.out));
    const f = rt._f64, S = rt._frm.size, { off } = rt._frm;
    for (let i = 0; i < this.count; i++) {
      const p = b.out + S * i;
      this.arkit.set(f.subarray((p + off.arkit) / 8, (p + off.arkit) / 8 + N_ARKIT), i * N_ARKIT);
      this.hr_bpm[i] = f[(p + off.hr_bpm) / 8];
      this.nhr[i] = f[(p + off.nhr) / 8];
    }
    return this.arkit;
  }
  /** Member i's last Frame. */
  frame(i) { return this._rt._frame(this._b.out + this._rt._frm.size * i); }
}

/** The face stage alone: mechanics and physiology values in, a Frame (components, events, ARKit) out. */
export class Face extends Handle {
  constructor(rt, h, faceModel) {
    const bufs = { regions: rt._alloc(32), out: rt._alloc(rt._frm.size) };
    super(rt, h, "winded_face_destroy", "winded_face_error", Object.values(bufs));
    this._b = bufs;
    this.faceModel = faceModel;
  }
  /** power W, power by region W [head, trunk, arms, legs], work over the last second J, NHR,
   * respiration breaths/min, EPOC ml/kg, dt_s since the previous frame. */
  push(powerW, regionsW, workJ, nhr, respirationRateBpm, epocMlKg, dtS) {
    this._alive();
    this._rt._put(this._b.regions, Array.from(regionsW), 4, "power by region");
    this._check(this._rt._x.winded_face_push(this._h, powerW, this._b.regions, workJ, nhr, respirationRateBpm, epocMlKg,
      dtS, this._b.out));
    return this._rt._frame(this._b.out);
  }
}

/** The physiology step alone. */
export class Heart extends Handle {
  constructor(rt, h) {
    const out = rt._alloc(rt._frm.size);
    super(rt, h, "winded_heart_destroy", "winded_heart_error", [out]);
    this._out = out;
  }
  /** Advance by dtS under powerWPerKg; nhrObserved NaN = the model, else measured (steerGain NaN) or a target. */
  step(powerWPerKg, dtS, nhrObserved = NaN, steerGain = NaN) {
    this._alive();
    this._check(this._rt._x.winded_heart_step(this._h, powerWPerKg, dtS, nhrObserved, steerGain, this._out));
    return this._rt._frame(this._out);
  }
}

/** A learned face model loaded into the module (destroy it after the characters that use it). */
export class FaceModel extends Handle {
  constructor(rt, h) {
    const io = rt._alloc(64);
    super(rt, h, "winded_face_model_destroy", null, [io]);
    this._io = io;
  }
  /** features [work_j, power_w, nhr, epoc_ml_kg] -> 4 components, unclipped. */
  predict(features) {
    this._alive();
    const rt = this._rt;
    rt._put(this._io, Array.from(features), 4, "features");
    const rc = rt._x.winded_face_model_predict(this._h, this._io, this._io + 32);
    if (rc) throw new WindedError("face model: predict failed", rc);
    return rt._f64.slice(this._io / 8 + 4, this._io / 8 + 8);
  }
}
