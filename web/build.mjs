// Copies the page's third-party scripts from node_modules (npm registry) into the Python
// package, so the installed page works offline (no CDN, no bundler: the page is plain ES
// modules with an import map).  Only the three.js addons the page imports are copied, with
// the files they import in turn.  Page sources in web/src are copied too.
import { cpSync, mkdirSync, rmSync, existsSync, readdirSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const out = join(here, "..", "src", "winded", "preview", "static");
const vendor = join(out, "vendor");
rmSync(vendor, { recursive: true, force: true });
mkdirSync(vendor, { recursive: true });
const nm = join(here, "node_modules");
const copies = [
  ["three/build/three.module.js", "three/build/three.module.js"],
  ["three/build/three.core.js", "three/build/three.core.js"],
  // addons used by web/src/main.js, and what they import ('three' itself aside)
  ["three/examples/jsm/loaders/GLTFLoader.js", "three/examples/jsm/loaders/GLTFLoader.js"],
  ["three/examples/jsm/utils/BufferGeometryUtils.js", "three/examples/jsm/utils/BufferGeometryUtils.js"],
  ["three/examples/jsm/utils/SkeletonUtils.js", "three/examples/jsm/utils/SkeletonUtils.js"],
  ["three/examples/jsm/controls/OrbitControls.js", "three/examples/jsm/controls/OrbitControls.js"],
  // runtime/wasm/examples/three_face.mjs (a BVH clip in three.js)
  ["three/examples/jsm/loaders/BVHLoader.js", "three/examples/jsm/loaders/BVHLoader.js"],
  ["three/LICENSE", "three/LICENSE"],
  // the page simplifies the head's index buffer for display (vertices and morph targets kept)
  ["meshoptimizer/meshopt_simplifier.js", "meshoptimizer/meshopt_simplifier.js"],
  ["meshoptimizer/LICENSE.md", "meshoptimizer/LICENSE.md"],
  ["uplot/dist/uPlot.esm.js", "uplot/uPlot.esm.js"],
  ["uplot/dist/uPlot.min.css", "uplot/uPlot.min.css"],
  ["uplot/LICENSE", "uplot/LICENSE"],
];
for (const [src, dst] of copies) {
  const s = join(nm, src);
  if (!existsSync(s)) { console.error(`build: missing ${s}; run npm ci in web/ first`); process.exit(1); }
  mkdirSync(dirname(join(vendor, dst)), { recursive: true });
  cpSync(s, join(vendor, dst), { recursive: true });
}
// libwinded as WebAssembly (runtime/wasm/build.sh) for the page's "compute: in page" mode;
// without it the page computes on the server only (and says so when asked to compute itself)
const wasmDir = join(here, "..", "runtime", "wasm");
if (existsSync(join(wasmDir, "winded-runtime.wasm"))) {
  mkdirSync(join(vendor, "winded"), { recursive: true });
  // the SIMD128 module and the one without it (winded-runtime.mjs picks by the browser)
  for (const f of ["winded-runtime.mjs", "winded-runtime.wasm", "winded-runtime-nosimd.wasm"])
    if (existsSync(join(wasmDir, f))) cpSync(join(wasmDir, f), join(vendor, "winded", f));
} else {
  console.log("build: runtime/wasm/winded-runtime.wasm is not built (runtime/wasm/build.sh): no in-page runtime");
}
// page sources: replace the previous copies (but never touch vendor/)
const srcDir = join(here, "src");
if (existsSync(srcDir)) {
  for (const name of readdirSync(out)) {
    if (name !== "vendor") rmSync(join(out, name), { recursive: true, force: true });
  }
  cpSync(srcDir, out, { recursive: true });
}
// the three.js example (served by winded preview at /examples/three_face.html)
const examples = join(wasmDir, "examples");
if (existsSync(examples)) cpSync(examples, join(out, "examples"), { recursive: true });
console.log(`build: vendor scripts and page sources copied to ${out}`);
