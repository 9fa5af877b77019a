cd <repo>
S="1+2,1+2+3,1+1.5+2,1+1.5+2+3,1+2+2.5,1+2.5,1+3,1+1.5+2+2.5+3"
.venv/bin/python <scratch>/scales/scales.py <scratch>/ft7_run/checkpoints/last.ckpt <scratch>/tune2/test <scratch>/scales/tune2_ft7_b.json 1,1.5,2,2.5,3 $S > <scratch>/scales/tune2_ft7_b.log 2>&1
.venv/bin/python <scratch>/scales/scales.py <scratch>/ft8_run/checkpoints/last.ckpt <scratch>/tune2/test <scratch>/scales/tune2_ft8_b.json 1,1.5,2,2.5,3 $S > <scratch>/scales/tune2_ft8_b.log 2>&1
