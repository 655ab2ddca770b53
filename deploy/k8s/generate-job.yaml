# ballast-synth on Kubernetes: an Indexed Job generates one shard per completion index
# (JOB_COMPLETION_INDEX, with the shard count passed as --shards, which must equal
# `completions`), all writing into one shared volume; the finalize Job builds the manifest and
# the COCO file once the generate Job has succeeded:
#
#   kubectl apply -f deploy/k8s/generate-job.yaml      # ConfigMap, PVC, generate Job
#   kubectl wait --for=condition=complete job/ballast-generate --timeout=24h
#   kubectl apply -f deploy/k8s/finalize-job.yaml
#
# A failed index is retried by Kubernetes (backoffLimitPerIndex); completed scenes are skipped.
apiVersion: v1
kind: ConfigMap
metadata:
  name: ballast-config
data:
  dataset.toml: |
    seed = 1
    gradations = ["fi7", "fi14", "fi23", "fi30", "fi39"]
    scenes_per_gradation = 4
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: ballast-data
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 200Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: ballast-generate
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 2
  # Exit status 75: a scene was left to another live pod (a predecessor lingering on a lost
  # node) and the rest is done; a replacement retries it without counting a failure, so a
  # slow predecessor cannot use up the index's backoff limit and fail the Job.
  podFailurePolicy:
    rules:
      - action: Ignore
        onExitCodes:
          containerName: generate
          operator: In
          values: [75]
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: generate
          image: ballast-synth:latest
          command: ["ballast-synth", "generate", "--config", "/config/dataset.toml",
                    "--out", "/data/dataset", "--shards", "4", "--threads", "2"]
          resources:
            requests: { cpu: "2", memory: 4Gi }
          volumeMounts:
            - { name: config, mountPath: /config }
            - { name: data, mountPath: /data }
      volumes:
        - name: config
          configMap: { name: ballast-config }
        - name: data
          persistentVolumeClaim: { claimName: ballast-data }
