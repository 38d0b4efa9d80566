# A Kubernetes Indexed Job that runs one sweep in 16 shards, one pod per shard, with no coordinator.
# Each pod gets JOB_COMPLETION_INDEX (0..15) from Kubernetes and runs shard index+1 of 16 into its own folder on a
# shared volume; `--resume` makes a restarted pod continue where it stopped. When the Job completes, merge:
#
#   kubectl apply -f scripts/cluster/k8s-sweep.yaml
#   kubectl wait --for=condition=complete job/armctl-sweep --timeout=2h
#   armctl sweep merge /results/thesis-montecarlo/shard-* --out /results/thesis-montecarlo/merged
#
# The image needs the armctl binary and the sweep file (here baked in at /work); the volume must be ReadWriteMany.
apiVersion: batch/v1
kind: Job
metadata:
  name: armctl-sweep
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimit: 32
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: sweep
          image: registry.example.com/armctl:latest
          workingDir: /work
          command: ["/bin/sh", "-c"]
          args:
            - >-
              K=$((JOB_COMPLETION_INDEX + 1));
              exec armctl sweep scenarios/sweeps/thesis-montecarlo.toml --shard "$K/16"
              --out "/results/thesis-montecarlo/shard-$K" --resume -q
          resources:
            requests: { cpu: "2", memory: "256Mi" }
            limits: { cpu: "2", memory: "512Mi" }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: armctl-results
