// The estimated pose as a solid jointed figure in three.js: a sphere per joint, a capsule per
// bone, a head; seen from the panel camera (so it lines up with the drawing) or from an orbit.
// The parts the estimate took from the prior (not drawn) are drawn faint.

import * as THREE from "three";
import { BONES, JOINTS, type Joints } from "./model";

const UP = new THREE.Vector3(0, 1, 0);

export class JointedFigure {
  readonly group = new THREE.Group();
  private joints = new Map<string, THREE.Mesh>();
  private bones: { a: string; b: string; mesh: THREE.Mesh }[] = [];
  private head: THREE.Mesh;
  private material: THREE.MeshStandardMaterial;
  /** The same colour, faint: for the parts taken from the prior. */
  private ghost: THREE.MeshStandardMaterial;

  constructor(color: string, radius = 0.035) {
    this.material = new THREE.MeshStandardMaterial({ color: new THREE.Color(color), roughness: 0.55, metalness: 0.05 });
    this.ghost = new THREE.MeshStandardMaterial({ color: new THREE.Color(color), roughness: 0.55, transparent: true, opacity: 0.3, depthWrite: false });
    const jointMat = new THREE.MeshStandardMaterial({ color: 0x333344, roughness: 0.6 });
    const sphere = new THREE.SphereGeometry(radius * 1.25, 16, 12);
    for (const j of JOINTS) {
      const m = new THREE.Mesh(sphere, jointMat);
      this.joints.set(j, m);
      this.group.add(m);
    }
    const capsule = new THREE.CapsuleGeometry(radius, 1, 4, 12);
    for (const [a, b] of BONES) {
      if (b === "head") continue;
      const mesh = new THREE.Mesh(capsule, this.material);
      this.bones.push({ a, b, mesh });
      this.group.add(mesh);
    }
    this.head = new THREE.Mesh(new THREE.SphereGeometry(0.11, 24, 16), this.material);
    this.group.add(this.head);
    this.group.visible = false;
  }

  setColor(color: string): void {
    this.material.color.set(color);
    this.ghost.color.set(color);
  }

  /** The bones drawn faint, by the joint each ends at. */
  faintBones(): string[] {
    const out = this.bones.filter((b) => b.mesh.material === this.ghost).map((b) => b.b);
    return this.head.material === this.ghost ? [...out, "head"] : out;
  }

  /** Poses the figure; the bones in `inferred` (by the joint each ends at) are drawn faint. */
  set(joints: Joints | null | undefined, inferred: ReadonlySet<string> = new Set()): void {
    if (!joints) {
      this.group.visible = false;
      return;
    }
    this.group.visible = true;
    for (const [name, mesh] of this.joints) {
      const p = joints[name];
      if (p) mesh.position.set(p[0], p[1], p[2]);
    }
    const a = new THREE.Vector3();
    const b = new THREE.Vector3();
    for (const bone of this.bones) {
      const pa = joints[bone.a];
      const pb = joints[bone.b];
      if (!pa || !pb) continue;
      bone.mesh.material = inferred.has(bone.b) ? this.ghost : this.material;
      a.set(pa[0], pa[1], pa[2]);
      b.set(pb[0], pb[1], pb[2]);
      const length = a.distanceTo(b);
      bone.mesh.position.copy(a).add(b).multiplyScalar(0.5);
      const dir = b.clone().sub(a).normalize();
      bone.mesh.quaternion.setFromUnitVectors(UP, dir.lengthSq() > 0 ? dir : UP);
      // The capsule's cylinder is 1 long; its caps add a radius at each end.
      bone.mesh.scale.set(1, Math.max(0.001, length - 0.02), 1);
    }
    this.head.material = inferred.has("head") ? this.ghost : this.material;
    const neck = joints["neck"];
    const top = joints["head"];
    if (neck && top) {
      // The head joint is the top of the neck bone; the skull sits just above it.
      const n = new THREE.Vector3(...neck);
      const t = new THREE.Vector3(...top);
      const dir = t.clone().sub(n).normalize();
      this.head.position.copy(t).addScaledVector(dir, 0.06);
    }
  }
}

/** A scene lit for figures: soft sky light and a key light. */
export function figureScene(): THREE.Scene {
  const scene = new THREE.Scene();
  scene.add(new THREE.HemisphereLight(0xffffff, 0x667788, 2.2));
  const key = new THREE.DirectionalLight(0xffffff, 1.6);
  key.position.set(2, 4, 3);
  scene.add(key);
  return scene;
}

/** A renderer whose pixels can be read back (tests check the canvas is not blank). */
export function renderer(canvas: HTMLCanvasElement, alpha: boolean): THREE.WebGLRenderer {
  const r = new THREE.WebGLRenderer({ canvas, antialias: true, alpha, preserveDrawingBuffer: true });
  r.setPixelRatio(Math.min(2, window.devicePixelRatio || 1));
  r.setClearColor(0x000000, alpha ? 0 : 1);
  return r;
}
