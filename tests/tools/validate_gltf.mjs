// Prints the Khronos glTF validator's report (JSON) for one .glb/.gltf file.
// External resources (images or buffers referenced by URI) are read relative to the file,
// so a missing or broken sidecar file is reported like any other problem.
// Usage: node tests/tools/validate_gltf.mjs <file>
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate_gltf.mjs <file.glb|file.gltf>");
  process.exit(2);
}
const bytes = new Uint8Array(await readFile(file));
const report = await validator.validateBytes(bytes, {
  uri: path.basename(file),
  maxIssues: 200,
  externalResourceFunction: async (uri) =>
    new Uint8Array(await readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)))),
});
console.log(JSON.stringify(report, null, 2));
