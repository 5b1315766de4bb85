// Crowd stepping speed of the WebAssembly runtime (bench/wasm_browser.py runs it in Chromium
// and in Node): N characters on a clip's world poses, each member at its own point of the
// looped clip (as runtime/tests/bench_winded.c), seeds 0..N-1; timed: pushWorldInPlace and
// the copy of the N x 52 weights out of the module (weights only, nothing drawn).
export function benchCrowd(rt, { bones, pos, rot, frames, fps }, N, minSeconds = 2, minSteps = 20) {
  const B = bones.length;
  const crowd = rt.createCrowd({ count: N, bones, rest: pos.subarray(0, 3 * B),
    options: Array.from({ length: N }, (_, i) => ({ seed: i })) });
  const { positions: P, rotations: R } = crowd.inputViews();
  const fill = (k) => {
    for (let i = 0; i < N; i++) {
      const fk = (k + i * 7) % frames;
      P.set(pos.subarray(3 * B * fk, 3 * B * (fk + 1)), 3 * B * i);
      R.set(rot.subarray(4 * B * fk, 4 * B * (fk + 1)), 4 * B * i);
    }
  };
  const warm = 3;
  for (let k = 0; k < warm; k++) { fill(k); crowd.pushWorldInPlace(k / fps); }
  let work = 0, steps = 0, k = warm, sum = 0;
  const start = performance.now();
  while (steps < minSteps || performance.now() - start < 1000 * minSeconds) {
    fill(k);
    const t0 = performance.now();
    const w = crowd.pushWorldInPlace(k / fps);
    sum += w[52 * (N - 1) + 24];  // read a weight: the copy is not dead code
    work += performance.now() - t0;
    steps++; k++;
  }
  const hr = crowd.hr_bpm[N - 1];
  crowd.destroy();
  return { members: N, steps, seconds: work / 1000, fps: steps / (work / 1000),
    us_per_character_frame: 1000 * work / (steps * N), last_hr_bpm: hr, checksum: sum };
}
