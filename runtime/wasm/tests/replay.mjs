// Replays a conformance op stream (written by tests/wasm_support.py) through the WebAssembly
// runtime and returns every output as one Float64Array; the same code runs in Node
// (tests/test_wasm_conformance.py, node replay.mjs) and in Chromium (imported by the page).
// The stream is flat float64s: an op code, then that op's fixed arguments (wasm_support.OPS).
const OPTION_KEYS = ["age_years", "sex", "height_m", "height_given", "mass_kg", "training_level", "hr_rest_bpm",
  "hr_max_bpm", "vo2max_ml_kg_min", "e0", "e1", "e2", "e3", "load_left_kg", "load_right_kg", "load_back_kg",
  "heart_model", "seed", "gap_s"];
// the record of a frame, in wasm_support.RECORD order
const RECORD_SCALARS = ["breath_puff", "gulp", "breath_cycle", "nhr", "hr_bpm", "vo2_ml_kg_min", "respiration_rate_bpm",
  "fatigue", "epoc_ml_kg", "energy_kcal", "power_w_per_kg", "power_w", "work_j"];

export function replay(rt, ops, blobs = []) {
  const out = [];
  let k = 0, ch = null, face = null, heart = null;
  const models = blobs.map((b) => rt.loadFaceModel(b));
  const take = (n) => { const v = ops.subarray(k, k + n); k += n; return v; };
  const opts = () => {
    const v = take(OPTION_KEYS.length), o = {};
    OPTION_KEYS.forEach((key, i) => { o[key] = v[i]; });
    o.expressiveness = [o.e0, o.e1, o.e2, o.e3];
    for (const e of ["e0", "e1", "e2", "e3"]) delete o[e];
    return o;
  };
  const model = (i) => (i < 0 ? null : models[i]);
  const record = (f) => {
    out.push(f.t_s, ...f.componentValues, ...f.arkit);
    for (const s of RECORD_SCALARS) out.push(f[s]);
    out.push(f.at_rest ? 1 : 0, f.fired);
  };
  while (k < ops.length) {
    const op = ops[k++];
    if (op === 1) {  // create a character: mode, n, ids, rest, options, model
      const mode = ops[k++], n = ops[k++];
      const ids = Array.from(take(n)), rest = take(3 * n).slice(), o = opts(), m = ops[k++];
      ch?.destroy();
      ch = rt.createCharacter({ bones: ids, rest, mode: mode ? "world" : "local", options: o, faceModel: model(m) });
    } else if (op === 2) {  // push local: t, gap, has_lp, has_rp, has_rr, lp?, lr, rp?, rr?
      const [t, gap, hlp, hrp, hrr] = take(5), n = ch.nBones;
      const lp = hlp ? take(3 * n) : null, lr = take(4 * n), rp = hrp ? take(3) : null, rr = hrr ? take(4) : null;
      record(ch.pushLocal(lp, lr, rp, rr, t, gap < 0 ? undefined : gap > 0));
      out.push(...ch.joints());
    } else if (op === 3) {  // push world: t, gap, has_rot, pos, rot?
      const [t, gap, hr] = take(3), n = ch.nBones;
      const pos = take(3 * n), rot = hr ? take(4 * n) : null;
      record(ch.pushWorld(pos, rot, t, gap < 0 ? undefined : gap > 0));
      out.push(...ch.joints());
    } else if (op === 4) record(ch.idle(ops[k++]));
    else if (op === 5) { const v = ops[k++]; ch.setMeasuredHr(Number.isNaN(v) ? null : v); }
    else if (op === 6) { const [v, tau] = take(2); ch.setNhrTarget(Number.isNaN(v) ? null : v, tau); }
    else if (op === 7) {  // create the face stage: options, body mass, displaced mass, dt nominal, model
      const o = opts(), [bm, dm, dt, m] = take(4);
      face?.destroy();
      face = rt.createFace({ options: o, bodyMassKg: bm, displacedMassKg: dm, dtNominalS: dt, faceModel: model(m) });
    } else if (op === 8) {  // face push: power, regions[4], work, nhr, rr, epoc, dt
      const v = take(10);
      record(face.push(v[0], v.subarray(1, 5), v[5], v[6], v[7], v[8], v[9]));
    } else if (op === 9) { heart?.destroy(); heart = rt.createHeart({ options: opts() }); }
    else if (op === 10) { const [p, dt, obs, gain] = take(4); record(heart.step(p, dt, obs, gain)); }
    else if (op === 11) {  // FACS of components[4], puff, gulp, cycle
      const v = take(7);
      const f = rt.facs({ componentValues: v.subarray(0, 4), breath_puff: v[4], gulp: v[5], breath_cycle: v[6] });
      out.push(...[...rt.facsNames].sort().map((name) => f[name]));  // by name, sorted
    } else if (op === 12) { const m = ops[k++]; out.push(...models[m].predict(take(4))); }
    else if (op === 13) {  // info of the character
      const i = ch.info();
      out.push(i.gaps, i.rejected_frames, i.displaced_mass_kg, i.scale, i.frames);
    } else throw new Error(`replay: unknown op ${op} at ${k - 1}`);
  }
  ch?.destroy(); face?.destroy(); heart?.destroy();
  models.forEach((m) => m.destroy());
  return Float64Array.from(out);
}

// node replay.mjs RUNTIME.mjs WASM OPS.f64 OUT.f64 [MODEL.wdface ...]
if (typeof process !== "undefined" && process.argv[1] && import.meta.url === (await import("node:url")).pathToFileURL(process.argv[1]).href) {
  const fs = await import("node:fs");
  const [runtimePath, wasmPath, opsPath, outPath, ...blobPaths] = process.argv.slice(2);
  const { load } = await import((await import("node:url")).pathToFileURL(runtimePath).href);
  const rt = await load(fs.readFileSync(wasmPath));
  const b = fs.readFileSync(opsPath);
  const ops = new Float64Array(b.buffer, b.byteOffset, b.byteLength / 8);
  const res = replay(rt, ops, blobPaths.map((p) => fs.readFileSync(p)));
  fs.writeFileSync(outPath + ".part", Buffer.from(res.buffer));
  fs.renameSync(outPath + ".part", outPath);
}
