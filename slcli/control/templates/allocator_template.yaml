# An allocator from slcli/control/templates/allocator_template.py (copied as my_allocator.py
# somewhere on PYTHONPATH):   slcli run allocation=my_allocator
_target_: my_allocator.TemplateAllocator
weights: []          # one relative share per cable; [] = all equal (eq. 20)
model_offsets: true
