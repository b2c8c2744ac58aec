# The rows of the evaluation table: the six two-link-arm sets a-f (protocols/evaluation.yaml).
a: [dataset=arm2_demo1]
b: [dataset=arm2_demo2]
c: [dataset=arm2_demo3]
d: [dataset=arm2_demo4]
e: [dataset=arm2_demo5]
f: [dataset=arm2_demo6]
