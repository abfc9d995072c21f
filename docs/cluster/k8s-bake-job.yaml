# Bakes an experiment's stimuli as a Kubernetes Indexed Job of N shards on a shared volume,
# then writes the manifest. Apply the first Job, wait for it, then apply the second:
#   kubectl apply -f k8s-bake-job.yaml -l step=shards
#   kubectl wait --for=condition=complete job/lacelab-bake --timeout=24h
#   kubectl apply -f k8s-bake-job.yaml -l step=manifest
# Set N in both `completions` and the SHARDS variable; the image holds the lacelab binary; the
# claim `lacelab-data` (ReadWriteMany) holds experiments/, baked/ and bake-cache/.
apiVersion: batch/v1
kind: Job
metadata:
  name: lacelab-bake
  labels: {step: shards}
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: bake
          image: registry.example.invalid/lacelab:latest
          env:
            - {name: SHARDS, value: "16"}
          command: ["/bin/sh", "-c"]
          # JOB_COMPLETION_INDEX is 0-based; --shard is 1-based.
          args:
            - >-
              lacelab bake /data/experiments/lace-curtain -o /data/baked
              --cache /data/bake-cache
              --shard $((JOB_COMPLETION_INDEX + 1))/$SHARDS
          resources:
            requests: {cpu: "4", memory: 8Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: lacelab-data}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: lacelab-bake-manifest
  labels: {step: manifest}
spec:
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: manifest
          image: registry.example.invalid/lacelab:latest
          command: ["lacelab", "bake", "/data/experiments/lace-curtain", "-o", "/data/baked",
                    "--cache", "/data/bake-cache"]
          resources:
            requests: {cpu: "1", memory: 2Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: lacelab-data}
