// Validates one glTF 2.0 binary (.glb) with the Khronos glTF validator and prints its report.
// Usage: node validate.mjs FILE.glb
// Exits 0 when the report has no errors, 1 when it has errors, 2 on a usage or read problem.
import { readFile } from "node:fs/promises";
import validator from "gltf-validator";

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate.mjs FILE.glb");
  process.exit(2);
}

let bytes;
try {
  bytes = new Uint8Array(await readFile(file));
} catch (e) {
  console.error(`${file}: cannot read: ${e.message}`);
  process.exit(2);
}

const report = await validator.validateBytes(bytes, {
  uri: file,
  maxIssues: 100,
  // An external resource would mean the exporter wrote a broken .glb: refuse to load any.
  externalResourceFunction: (uri) => Promise.reject(new Error(`external resource ${uri} not allowed`)),
});
console.log(JSON.stringify(report, null, 2));
const { numErrors, numWarnings } = report.issues;
console.error(`${file}: ${numErrors} errors, ${numWarnings} warnings`);
process.exit(numErrors > 0 ? 1 : 0);
