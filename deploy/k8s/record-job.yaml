# A sylva recording split over 8 pods: a Kubernetes Indexed Job. Pod i renders the i-th of 8
# contiguous parts of the flythrough (`sylva fly --shard-from-env` reads JOB_COMPLETION_INDEX,
# which Kubernetes sets, and JOB_COMPLETIONS, set below to .spec.completions). Every pod writes
# into one shared volume: the frames under their global numbers (frame_00000.png …) and its
# part's budget-A-B.json and frames-A-B.jsonl, so that nothing collides. The light fields are
# cached on the volume too: bake them once first (`sylva bake`) so that the pods load them;
# pods that bake the same species at once still leave a valid entry.
#
# When all pods are done, join the budgets (see the README, "Sharded recording"):
#   sylva budget merge /data/out/demo
#
# The image is one you build: the sylva binary and Debian's mesa-vulkan-drivers (lavapipe), or
# a GPU's Vulkan driver. The volume must be ReadWriteMany.
apiVersion: batch/v1
kind: Job
metadata:
  name: sylva-record-demo
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  # A pod that fails (a node lost) is retried for its index alone.
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      # SIGTERM stops sylva after the frame in flight, with the part's budget written
      # (marked interrupted; resume it with --resume).
      terminationGracePeriodSeconds: 120
      containers:
        - name: fly
          image: registry.example.com/sylva:latest
          command:
            - sylva
            - fly
            - /data/scenarios/demo.ron
            - --size
            - 1920x1080
            - --shard-from-env
            - --out
            - /data/out/demo
            - --cache
            - /data/cache/lightfields
          env:
            - name: JOB_COMPLETIONS
              value: "8" # keep equal to .spec.completions
          resources:
            requests:
              cpu: "4"
              memory: 4Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: sylva-data
