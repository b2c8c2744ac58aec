# The rows of the quick evaluation table: the first two two-link-arm sets (profile/quick.yaml).
a: [dataset=arm2_demo1]
b: [dataset=arm2_demo2]
