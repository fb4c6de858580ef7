# Merges the parts that every pod of deploy/kubernetes/sweep-job.yaml wrote into one ranked
# /results/sweep/summary.parquet and timeseries.parquet. Apply it once the sweep Job is
# complete (`kubectl wait --for=condition=complete job/oilfilm-sweep`): Kubernetes Jobs
# have no dependency of their own. It fails, naming the missing candidates, when a shard's
# candidates are not all there.
apiVersion: batch/v1
kind: Job
metadata:
  name: oilfilm-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: oilfilm:latest
          command: ["oilfilm", "merge", "/results/sweep"]
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: oilfilm-results }
