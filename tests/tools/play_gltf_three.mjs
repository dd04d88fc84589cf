// Plays a .glb with three.js's GLTFLoader and AnimationMixer (what ComfyUI's Preview 3D uses) and
// prints JSON: per requested time, the names of the meshes shown (world scale above one half) and,
// per shown mesh, the index of its strongest morph target.
// Usage: node tests/tools/play_gltf_three.mjs <file.glb> <seconds> [<seconds> ...]
import { readFile } from "node:fs/promises";
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";

const [file, ...timeArguments] = process.argv.slice(2);
if (!file || timeArguments.length === 0) {
  console.error("usage: node play_gltf_three.mjs <file.glb> <seconds> [<seconds> ...]");
  process.exit(2);
}
// Textures decode through browser image APIs that Node lacks; the loader then goes on without them,
// which is all this check needs (geometry, morph targets, animation).
globalThis.self = globalThis;
const reportError = console.error;
console.error = (message, ...rest) => {
  if (!String(message).startsWith("THREE.GLTFLoader: Couldn't load texture")) reportError(message, ...rest);
};
const bytes = await readFile(file);
const gltf = await new GLTFLoader().parseAsync(bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength), "");
const meshes = [];
gltf.scene.traverse((object) => { if (object.isMesh) meshes.push(object); });
const mixer = new THREE.AnimationMixer(gltf.scene);
for (const clip of gltf.animations) mixer.clipAction(clip).play();

const scale = new THREE.Vector3();
const samples = [];
for (const seconds of timeArguments.map(Number)) {
  mixer.setTime(seconds);
  gltf.scene.updateMatrixWorld(true);
  const shown = meshes.filter((mesh) => {
    mesh.matrixWorld.decompose(new THREE.Vector3(), new THREE.Quaternion(), scale);
    return scale.x > 0.5;
  });
  samples.push({
    seconds,
    shown: shown.map((mesh) => mesh.name),
    strongest_target: shown.map((mesh) => {
      const influences = mesh.morphTargetInfluences ?? [];
      return influences.length ? influences.indexOf(Math.max(...influences)) : null;
    }),
  });
}
console.log(JSON.stringify({ animations: gltf.animations.map((clip) => clip.name), samples }));
