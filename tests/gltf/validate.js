// Validates one .glb or .gltf file with the Khronos glTF validator (pinned in package.json).
// Prints the report's issue counts and every message as JSON; exits 1 when it has errors.
'use strict';
const fs = require('fs');
const validator = require('gltf-validator');

const path = process.argv[2];
if (!path) {
  console.error('usage: node validate.js FILE.glb');
  process.exit(2);
}
validator
  .validateBytes(new Uint8Array(fs.readFileSync(path)), { maxIssues: 100 })
  .then((report) => {
    console.log(JSON.stringify({ issues: report.issues, info: report.info }));
    process.exit(report.issues.numErrors > 0 ? 1 : 0);
  })
  .catch((e) => {
    console.error(`${path}: ${e}`);
    process.exit(2);
  });
