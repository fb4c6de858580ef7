# An oilfilm sweep as a Kubernetes Indexed Job: pod i runs shard i of `completions`.
#
#   kubectl create configmap oilfilm-study --from-file=study.toml=studies/ice_hybrid_rules.toml
#   kubectl apply -f deploy/kubernetes/sweep-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/oilfilm-sweep
#   kubectl apply -f deploy/kubernetes/merge-job.yaml      # one ranked summary.parquet
#
# Kubernetes sets JOB_COMPLETION_INDEX in each pod but not the completion count, so
# OILFILM_SHARD_COUNT below must equal `completions`. All pods write parts of one results
# directory on a ReadWriteMany volume; `--resume` lets a restarted pod (node loss,
# eviction) continue without recomputing or duplicating its finished candidates.
# The image is any image with the `oilfilm` binary on PATH (e.g. built with
# `cargo install --path .` on a Debian base).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: oilfilm-results
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 20Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: oilfilm-sweep
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 16
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: oilfilm
          image: oilfilm:latest
          command: ["oilfilm", "run", "/study/study.toml", "--out", "/results/sweep", "--resume"]
          env:
            - name: OILFILM_SHARD_COUNT
              value: "8"          # = completions
            - name: RAYON_NUM_THREADS
              value: "4"          # = the CPU request: cases run in parallel on it
          resources:
            requests: { cpu: "4", memory: 4Gi }
            limits: { memory: 8Gi }
          volumeMounts:
            - { name: study, mountPath: /study, readOnly: true }
            - { name: results, mountPath: /results }
      volumes:
        - name: study
          configMap: { name: oilfilm-study }
        - name: results
          persistentVolumeClaim: { claimName: oilfilm-results }
