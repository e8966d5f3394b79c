// Khronos glTF-Validator on one file: prints its report (JSON) on stdout.
// usage: node validate.mjs FILE.glb|FILE.gltf
import { readFileSync } from "node:fs";
import validator from "gltf-validator";

const path = process.argv[2];
const report = await validator.validateBytes(new Uint8Array(readFileSync(path)), {
  uri: path,
  maxIssues: 100,
});
process.stdout.write(JSON.stringify(report));
