// Types of winded-runtime.mjs (libwinded compiled to WebAssembly).  docs/runtime.md, "JavaScript".

/** Every option of `winded live` / the character file; units in the names.  Omitted = default. */
export interface Options {
  age_years?: number;            // 10-100, default 30
  sex?: "unspecified" | "female" | "male" | 0 | 1 | 2;
  height_m?: number;             // 1.0-2.5: rescales the motion (height_given defaults to true when set)
  height_given?: boolean | 0 | 1;
  mass_kg?: number;              // 20-300, default 70
  training_level?: number;       // Firstbeat activity class 0-10, default 5
  hr_rest_bpm?: number | null;   // null/NaN: NetFit chart
  hr_max_bpm?: number | null;    // null/NaN: Tanaka 2001
  vo2max_ml_kg_min?: number | null;
  expressiveness?: ArrayLike<number>; // 4 values 0-5: mouth_stretch, mouth_open, eye_squint, brows
  load_left_kg?: number;
  load_right_kg?: number;
  load_back_kg?: number;
  heart_model?: "improved" | "paper" | 0 | 1;
  seed?: number | bigint;        // events' random stream
  gap_s?: number;                // stream pause that counts as a gap, default 0.5 s
}

/** Numbers: a flat typed array / array, or rows ([[x, y, z], ...]). */
export type Numbers = ArrayLike<number> | number[][];
/** Unity HumanBodyBones names ("LeftUpperArm") or ids, strictly increasing ids, Hips first. */
export type Bones = (string | number)[];

export interface Components { mouth_stretch: number; mouth_open: number; eye_squint: number; brows: number; }

export class WindedError extends Error {
  /** 1 argument, 2 input, 3 format, 4 state (winded.h enum winded_status) */
  code: number;
}

export const COMPONENTS: readonly ["mouth_stretch", "mouth_open", "eye_squint", "brows"];
/** ARKit spelling-insensitive key: 'browDown_L', 'BrowDownLeft', 'brow_down.l' -> 'browdownleft'. */
export function normalizeName(name: string): string;
/** Load the module: a URL (default ./winded-runtime.wasm next to the .mjs), the bytes, or a compiled module. */
/** Loads winded-runtime.wasm (SIMD128) by default, winded-runtime-nosimd.wasm where simdSupported() is false. */
export function load(source?: string | URL | ArrayBuffer | ArrayBufferView | WebAssembly.Module): Promise<Runtime>;
/** Whether the engine runs WebAssembly SIMD128. */
export function simdSupported(): boolean;

export class Frame {
  t_s: number;
  /** mouth_stretch, mouth_open, eye_squint (0..1), brows (-1..1, + lowered) */
  componentValues: Float64Array;
  /** 52 ARKit weights 0..1 in Runtime.arkitNames (Apple's) order */
  arkit: Float64Array;
  breath_puff: number; gulp: number; breath_cycle: number;
  nhr: number; hr_bpm: number; vo2_ml_kg_min: number; respiration_rate_bpm: number; fatigue: number;
  epoc_ml_kg: number; energy_kcal: number; power_w_per_kg: number; power_w: number; work_j: number;
  at_rest: boolean;
  /** bit 0: a breath puff started this frame, bit 1: a gulp */
  fired: number;
  readonly components: Components;
  /** ARKit weight by name, spelling-insensitive; undefined if the name is not ARKit */
  weight(name: string): number | undefined;
  weights(): Record<string, number>;
  facs(): Record<string, number>;
}

export interface Info {
  n_bones: number; n_segments: number; stature_estimate_m: number; scale: number; body_mass_kg: number;
  displaced_mass_kg: number; frames: number; gaps: number; rejected_frames: number; in_gap: number;
  t_last_s: number; bytes: number;
}

declare class Handle {
  /** Free the handle now (otherwise when it is garbage-collected). */
  destroy(): void;
}

export class Character extends Handle {
  readonly bones: number[];
  readonly nBones: number;
  readonly mode: "local" | "world";
  /** local positions (n x 3 or null = rest offsets), local rotations (n x 4, x y z w), model root (null = identity).
   * gap: undefined = by time (> gap_s), true = the stream paused before this frame. */
  pushLocal(localPos: Numbers | null, localRot: Numbers, rootPos: Numbers | null, rootRot: Numbers | null,
            t_s: number, gap?: boolean): Frame;
  /** world positions (n x 3, m), world rotations (n x 4) or null (swing from the positions) */
  pushWorld(pos: Numbers, rot: Numbers | null, t_s: number, gap?: boolean): Frame;
  idle(t_s: number): Frame;
  joints(): Float64Array;
  setExpressiveness(values: ArrayLike<number>): void;
  setLoads(leftKg?: number, rightKg?: number, backKg?: number): void;
  setMeasuredHr(hrBpm: number | null): void;
  setNhrTarget(nhr: number | null, tauS?: number): void;
  info(): Info;
}

export class Crowd extends Handle {
  readonly count: number;
  readonly nBones: number;
  /** count x 52 ARKit weights of the last step, member-major */
  readonly arkit: Float64Array;
  readonly hr_bpm: Float64Array;
  readonly nhr: Float64Array;
  pushWorld(pos: Numbers, rot: Numbers | null, t_s: number): Float64Array;
  inputViews(): { positions: Float64Array; rotations: Float64Array };
  pushWorldInPlace(t_s: number, withRotations?: boolean): Float64Array;
  frame(i: number): Frame;
}

export class Face extends Handle {
  push(powerW: number, regionsW: ArrayLike<number>, workJ: number, nhr: number, respirationRateBpm: number,
       epocMlKg: number, dtS: number): Frame;
}

export class Heart extends Handle {
  step(powerWPerKg: number, dtS: number, nhrObserved?: number, steerGain?: number): Frame;
}

export class FaceModel extends Handle {
  predict(features: ArrayLike<number>): Float64Array;
}

export class Runtime {
  readonly version: string;
  /** true for the SIMD128 build, false for winded-runtime-nosimd.wasm */
  readonly simd: boolean;
  readonly boneNames: string[];
  readonly boneParents: number[];
  readonly arkitNames: string[];
  readonly facsNames: string[];
  boneId(name: string): number;
  arkitIndex(name: string): number;
  createCharacter(spec: { bones: Bones; rest: Numbers; mode?: "local" | "world"; options?: Options;
                          faceModel?: FaceModel | null }): Character;
  createCrowd(spec: { count: number; bones: Bones; rest: Numbers; options?: Options | Options[];
                      mode?: "world" }): Crowd;
  createFace(spec: { options?: Options; bodyMassKg: number; displacedMassKg: number; dtNominalS?: number;
                     faceModel?: FaceModel | null }): Face;
  createHeart(spec?: { options?: Options }): Heart;
  loadFaceModel(bytes: ArrayBuffer | ArrayBufferView): FaceModel;
  facs(frame: { componentValues: ArrayLike<number>; breath_puff: number; gulp: number; breath_cycle: number }):
    Record<string, number>;
}
