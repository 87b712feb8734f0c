"""Renders roam's kustomizations (deploy/k8s) without a kustomize binary
and validates every rendered object against the Kubernetes API schemas.

CI has no kustomize or kubectl, so this applies what roam's kustomization.yaml files
use, and nothing more: `resources` (files, or a directory holding a
kustomization.yaml), `namespace`, `images` (newName / newTag by container image
name), `configMapGenerator` (files, labels; the name gets kustomize's content-hash
suffix and every reference to it is rewritten) and `patches` given as inline JSON
6902 operations with a `target`. Any other field is an error, so a kustomization
that grows a feature this renderer lacks fails the test instead of rendering wrong.

Usage: k8s_render.py DIR [--validate VERSION] [--json OUT]
  --validate VERSION   kubernetes-validate in strict mode against that API version
  --json OUT           the rendered objects as one JSON list (for the Rust tests)
Exit status 0 when it rendered (and validated), 1 with the problems otherwise.
"""

import argparse
import copy
import hashlib
import json
import os
import sys

import yaml

KNOWN = {"apiVersion", "kind", "namespace", "resources", "images", "configMapGenerator", "patches"}
WORKLOADS = {"Job", "Deployment", "StatefulSet", "DaemonSet"}


def load_docs(path):
    with open(path) as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


def config_map(gen, base_dir):
    """A generated ConfigMap with kustomize's hash suffix (over the sorted data)."""
    data = {}
    for f in gen.get("files", []):
        with open(os.path.join(base_dir, f)) as fh:
            data[os.path.basename(f)] = fh.read()
    labels = gen.get("options", {}).get("labels", {})
    digest = hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:10]
    name = f"{gen['name']}-{digest}"
    cm = {"apiVersion": "v1", "kind": "ConfigMap", "metadata": {"name": name}, "data": data}
    if labels:
        cm["metadata"]["labels"] = dict(labels)
    return gen["name"], cm


def pod_specs(obj):
    spec = obj.get("spec", {})
    if obj.get("kind") in WORKLOADS:
        yield spec["template"]["spec"]


def containers(obj):
    for ps in pod_specs(obj):
        yield from ps.get("initContainers", [])
        yield from ps.get("containers", [])


def rename_config_maps(obj, names):
    for ps in pod_specs(obj):
        for v in ps.get("volumes", []):
            cm = v.get("configMap")
            if cm and cm.get("name") in names:
                cm["name"] = names[cm["name"]]


def set_images(obj, images):
    for c in containers(obj):
        name = c["image"].split(":")[0]
        for img in images:
            if img["name"] == name:
                c["image"] = f"{img.get('newName', name)}:{img['newTag']}" if "newTag" in img else img.get("newName", name)


def pointer(doc, path):
    """The parent and the last key of a JSON pointer."""
    parts = [p.replace("~1", "/").replace("~0", "~") for p in path.lstrip("/").split("/")]
    node = doc
    for p in parts[:-1]:
        node = node[int(p)] if isinstance(node, list) else node[p]
    return node, parts[-1]


def apply_op(doc, op):
    parent, key = pointer(doc, op["path"])
    kind = op["op"]
    if kind == "add":
        if isinstance(parent, list):
            parent.insert(len(parent) if key == "-" else int(key), op["value"])
        else:
            parent[key] = op["value"]
    elif kind == "replace":
        if isinstance(parent, list):
            parent[int(key)] = op["value"]
        else:
            if key not in parent:
                raise KeyError(f"replace: no {op['path']}")
            parent[key] = op["value"]
    elif kind == "remove":
        del parent[int(key) if isinstance(parent, list) else key]
    else:
        raise ValueError(f"JSON 6902 op {kind!r} is not supported by this renderer")


def matches(obj, target):
    meta = obj.get("metadata", {})
    group, _, version = obj.get("apiVersion", "").rpartition("/")
    checks = {"kind": obj.get("kind"), "name": meta.get("name"), "group": group, "version": version}
    return all(checks.get(k) == v for k, v in target.items())


def render(directory):
    with open(os.path.join(directory, "kustomization.yaml")) as f:
        k = yaml.safe_load(f)
    unknown = set(k) - KNOWN
    if unknown:
        raise ValueError(f"{directory}/kustomization.yaml: fields this renderer does not apply: {sorted(unknown)}")
    objs = []
    for r in k.get("resources", []):
        path = os.path.join(directory, r)
        objs.extend(render(path) if os.path.isdir(path) else load_docs(path))
    names = {}
    for gen in k.get("configMapGenerator", []):
        plain, cm = config_map(gen, directory)
        names[plain] = cm["metadata"]["name"]
        objs.append(cm)
    for obj in objs:
        rename_config_maps(obj, names)
        set_images(obj, k.get("images", []))
        if "namespace" in k and obj.get("kind") != "Namespace":
            obj.setdefault("metadata", {})["namespace"] = k["namespace"]
    for p in k.get("patches", []):
        ops = yaml.safe_load(p["patch"])
        hit = [o for o in objs if matches(o, p["target"])]
        if not hit:
            raise ValueError(f"{directory}: patch target {p['target']} matches nothing")
        for o in hit:
            for op in ops:
                apply_op(o, op)
    return copy.deepcopy(objs)


def validate(objs, version):
    import kubernetes_validate

    problems = []
    for o in objs:
        name = f"{o.get('kind')}/{o.get('metadata', {}).get('name')}"
        try:
            kubernetes_validate.validate(o, version, strict=True)
        except kubernetes_validate.ValidationError as e:
            problems.append(f"{name}: {e.message} at {'/'.join(str(p) for p in e.path)}")
        except Exception as e:  # an unknown version or kind
            problems.append(f"{name}: {type(e).__name__}: {e}")
    return problems


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--validate", metavar="VERSION")
    ap.add_argument("--json", metavar="OUT")
    a = ap.parse_args()
    objs = render(a.dir)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(objs, f, indent=1)
    if a.validate:
        problems = validate(objs, a.validate)
        for p in problems:
            print(p)
        if problems:
            return 1
        print(f"{len(objs)} objects valid against Kubernetes {a.validate} (strict)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
