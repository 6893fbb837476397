// Loads one .glb with three.js's GLTFLoader (as the browser client does) and prints what it found:
// meshes, skinned meshes, bones and animation tracks, as JSON.
// Usage: node load-three.mjs FILE.glb
// Exits 0 when the file loads with a skinned mesh and an animation, 1 otherwise, 2 on a usage error.
import { readFile } from "node:fs/promises";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";

const file = process.argv[2];
if (!file) {
  console.error("usage: node load-three.mjs FILE.glb");
  process.exit(2);
}
const bytes = await readFile(file);
const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
const loader = new GLTFLoader();
loader.parse(
  buffer,
  "",
  (gltf) => {
    let meshes = 0, skinned = 0, bones = 0;
    gltf.scene.traverse((o) => {
      if (o.isMesh) meshes += 1;
      if (o.isSkinnedMesh) skinned += 1;
      if (o.isBone) bones += 1;
    });
    const clips = gltf.animations.map((a) => ({ name: a.name, duration: a.duration, tracks: a.tracks.length }));
    console.log(JSON.stringify({ meshes, skinned, bones, clips }));
    process.exit(skinned > 0 && clips.length > 0 ? 0 : 1);
  },
  (err) => {
    console.error(`${file}: three.js could not load it: ${err && err.message ? err.message : err}`);
    process.exit(1);
  },
);
